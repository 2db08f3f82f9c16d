# The longer tour: every sampler and randomization against every Genz family and an
# expression integrand, d = 1 to 8. About 3-6 minutes on 2 cores.
name: lecture
description: Every sampler, randomization and integrand shipped so far.
seed: 7
trials: 32
n: {powers_of_two: [4, 18]}
dims: [1, 2, 4, 8]
samplers:
  - {name: random, trials: 128}
  - {name: jittered, n: [16, 64, 256, 1024, 4096, 16384, 65536, 262144]}
  - halton                                  # deterministic: one trial, |error| fitted
  - {name: halton, randomize: permute_digits}
  - sobol                                   # deterministic: one trial, |error| fitted
  - {name: sobol, randomize: shift}
  - {name: sobol, randomize: owen}
integrands:
  - {name: genz_oscillatory, a: 2.0, u: 0.3}
  - {name: genz_product_peak, a: 5.0, u: 0.5}
  - {name: genz_corner_peak, a: 1.0}
  - {name: genz_gaussian, a: 5.0, u: 0.5}
  - {name: genz_continuous, a: 5.0, u: 0.5}
  # u = 0.3, not 0.5: a jump on a dyadic line x_j = 1/2 is resolved exactly by every
  # elementary interval of a base-2 net, and scrambled Sobol then keeps its N^-3/2.
  - {name: genz_discontinuous, a: 2.0, u: 0.3}
  - {name: wave, expr: "1.0 + cos(2*M_PI*x[0]) * x[d-1]", exact: 1.0, dims: [2, 4, 8]}
fit: {n_min: 256}
expect:
  # MC converges at N^-1/2 in every dimension.
  - {sampler: random, slope: [-0.58, -0.42]}
  # Scrambled Sobol on a smooth integrand in low dimension: ~N^-3/2.
  - {sampler: sobol, randomize: owen, integrand: genz_oscillatory, d: 2, slope_below: -1.3}
  # The discontinuity costs scrambled nets their N^-3/2: ~N^-(1/2 + 1/(2d)).
  - {sampler: sobol, randomize: owen, integrand: genz_discontinuous, d: 2, slope: [-1.0, -0.6]}
  # Stratification: N^-(1/2 + 1/d) for smooth f.
  - {sampler: jittered, integrand: genz_oscillatory, d: 2, slope: [-1.15, -0.85]}
