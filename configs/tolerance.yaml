# Integrate to a tolerance (docs/integrate.md): every cell runs every stopping criterion
# its sampler admits -- clt and mc_guaranteed on iid points, rqmc_t on any randomized
# sampler, fourier_cone on the shifted lattice, walsh_cone on the LMS-scrambled Sobol
# net -- at each tolerance, 20 times with independent randomizations, and the report
# shows coverage (how often the true error was within the tolerance; nominal 99 % for
# the probabilistic criteria, 100 % for the cone criteria, whose bound is deterministic
# on their cone) and the measured n and seconds. What the theory promises, and where it
# does not (the expectations below say both):
# - gauss, kink, jump: finite variance; clt and rqmc_t cover asymptotically,
#   mc_guaranteed for kurtosis below its bound, the cone criteria where the coefficients
#   decay as their cone assumes: the smooth Gaussian, and for walsh_cone the jump at the
#   dyadic point 1/2 (a Walsh function itself); for fourier_cone the jump lies outside
#   its cone (slowly decaying Fourier coefficients) and it under-covers;
# - heavy: (1 - x0)^-0.8 has infinite variance: clt's sample variance is too small most
#   of the time and its coverage falls far below nominal; mc_guaranteed's kurtosis bound
#   fails too, and rqmc_t's replicate means are heavy-tailed as well;
# - spike: a peak of width 0.004 the first 1024 points of a lattice or net mostly miss:
#   the first Fourier / Walsh coefficients look like a constant's, so fourier_cone and
#   walsh_cone stop at once claiming success -- a function outside their cone.
name: tolerance
seed: 2026
trials: 4
n: [1024, 4096]                  # a small convergence ladder beside the tolerance runs
dims: [2, 8, 32]
samplers:
  - random
  - {name: sobol, randomize: lms}
  - {name: lattice, randomize: shift}
integrands:
  - {name: genz_gaussian, a: 1.0, u: 0.5}        # smooth
  - {name: genz_continuous, a: 1.0, u: 0.5}      # kink
  # discontinuous (jumps at x0 = 0.5 and x1 = 0.5); not at d = 32, where f reaches
  # e^(a d / 2) ~ e^8 and the absolute tolerances need far more than n_max samples
  - {name: genz_discontinuous, a: 0.5, u: 0.5, dims: [2, 8]}
  # infinite variance; it depends on x0 alone, so d = 8 would repeat d = 2
  - {name: heavy, expr: "pow(1.0 - x[0], -0.8)", exact: 5.0, dims: [2]}
  # 1 + 1000 exp(-40000 |x - (0.3, 0.7)|^2): integral 1 + pi / 40 (the tails past the
  # cube are below 1e-300)
  - {name: spike, expr: "1.0 + 1000.0 * exp(-40000.0 * ((x[0] - 0.3) * (x[0] - 0.3) + (x[1] - 0.7) * (x[1] - 0.7)))",
     exact: 1.0785398163397448, dims: [2]}
tolerances:
  absolute: [2.0e-2, 1.0e-3]
  relative: [1.0e-2]
  alpha: 0.01
  replications: 16               # rqmc_t's independent randomizations per run
  n_max: 1048576                 # 2^20 samples per run at most (stopped_by: n_max)
replications_of_run: 20
expect:
  # What the theory promises: the probabilistic criteria cover at their nominal 99 %
  # (20 runs: at least 19 covered) on the finite-variance integrands ...
  - {criterion: clt, integrand: genz_gaussian, coverage_at_least: 0.95}
  - {criterion: clt, integrand: genz_continuous, coverage_at_least: 0.95}
  # (the jump at tolerances the budget reaches: at 1e-3 absolute most runs end at n_max)
  - {criterion: clt, integrand: genz_discontinuous, tolerance_kind: relative, coverage_at_least: 0.95}
  - {criterion: clt, integrand: genz_discontinuous, tolerance: 2.0e-2, coverage_at_least: 0.95}
  - {criterion: rqmc_t, integrand: genz_gaussian, coverage_at_least: 0.95}
  - {criterion: rqmc_t, integrand: genz_continuous, coverage_at_least: 0.95}
  # ... and the cone criteria always on the smooth Gaussian (inside the cone).
  - {criterion: fourier_cone, integrand: genz_gaussian, coverage_at_least: 1.0}
  - {criterion: walsh_cone, integrand: genz_gaussian, coverage_at_least: 1.0}
  - {criterion: walsh_cone, integrand: genz_discontinuous, coverage_at_least: 1.0}
  # Where they are known to fail, shown: the runs establish the under-coverage (the
  # whole 95 % interval below 0.95, where the criteria claim 99 % or 100 %).
  - {criterion: clt, integrand: heavy, coverage_below: 0.95, use: ci}
  - {criterion: mc_guaranteed, integrand: heavy, coverage_below: 0.95, use: ci}
  - {criterion: rqmc_t, integrand: heavy, coverage_below: 0.95, use: ci}
  - {criterion: fourier_cone, integrand: spike, coverage_below: 0.95, use: ci}
  - {criterion: walsh_cone, integrand: spike, coverage_below: 0.95, use: ci}
  - {criterion: fourier_cone, integrand: genz_discontinuous, d: 8, tolerance_kind: absolute, coverage_below: 0.95, use: ci}
  # Cost, measured: the cone and rqmc_t criteria reach 1e-3 on the Gaussian at d = 32
  # within half a second (the first call of a kernel variant builds it: not the median).
  - {criterion: walsh_cone, integrand: genz_gaussian, d: 32, tolerance: 1.0e-3, seconds_below: 0.5}
  - {criterion: fourier_cone, integrand: genz_gaussian, d: 32, tolerance: 1.0e-3, seconds_below: 0.5}
  - {criterion: rqmc_t, integrand: genz_gaussian, d: 32, tolerance: 1.0e-3, seconds_below: 0.5}
