# Quadrature beside Monte Carlo and QMC, and the curse of dimensionality: tensor rules
# converge as N^-r/s, so their slopes flatten as s grows while Monte Carlo keeps N^-1/2.
# crossover.csv gives the N where Monte Carlo overtakes each rule. ~1-2 minutes.
name: quadrature
seed: 5
trials: 32
n: {powers_of_two: [4, 18]}
dims: [1, 2, 3, 4, 6]
samplers:
  - {name: random, trials: 64}
  - {name: sobol, randomize: owen}
  - trapezoid
  - simpson
  # Spectral: reaches rounding with a few dozen nodes per axis, so a shorter ladder.
  - {name: gauss_legendre, n: [16, 32, 64, 128, 256, 512, 1024, 2048]}
integrands:
  - {name: genz_gaussian, a: 2.0, u: 0.3}
  - {name: genz_oscillatory, a: 1.5, u: 0.2}
fit: {n_min: 256}
expect:
  - {sampler: random, slope: [-0.6, -0.4]}
  - {sampler: trapezoid, d: 1, slope: [-2.1, -1.9]}
  - {sampler: trapezoid, d: 2, slope: [-1.1, -0.9]}
  - {sampler: trapezoid, d: 4, slope: [-0.6, -0.4]}
  - {sampler: simpson, d: 2, slope: [-2.1, -1.9]}
  # In d = 4 and 6 the reachable grids have m = 4..22 and 2..8 panels per axis and
  # N = (m+1)^d, so over this window the C h^4 error model itself predicts slopes of
  # -1.11 and -0.84, not the asymptotic -4/4 and -4/6 (slopes.csv: window_slope).
  - {sampler: simpson, d: 4, slope: [-1.25, -1.0]}
  - {sampler: simpson, d: 6, slope: [-1.05, -0.75]}
