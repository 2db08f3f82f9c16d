# Numerical hazards on the device, each with an expectation that `mcqcl check` verifies
# (README, "Numerical guarantees"). Under a minute on 2 cores; tests/test_stability.py
# runs it. Every expectation is about what the analysis says of a hard case: a status
# or a heavy-tail flag instead of a slope that lies.
name: stability
description: Exact estimates, infinite variance, heavy-tailed scrambles, a singular
  boundary point, a plateau and Sobol' at d = 1000 and 21201.
seed: 11
trials: 64
n: {powers_of_two: [4, 14]}
dims: [1, 1000, 21201]
samplers:
  - {name: random, dims: [1]}
  # (owen stops at d = 1000 to keep this study short: its per-dimension stream state is
  # the largest; tests/test_stability.py runs it at d = 21201)
  - {name: sobol, randomize: owen, dims: [1, 1000]}
  - {name: sobol, randomize: lms, dims: [1]}
  - sobol                                  # unrandomized: point 0 is the origin
  - {name: sobol, randomize: shift, dims: [1000, 21201]}
integrands:
  # Exact at every N (compensated sums): error 0, so no slope, status zero_error.
  - {name: constant, expr: "0.7", exact: 0.7, dims: [1]}
  # Finite mean 4, infinite variance: replicate errors are heavy tailed (tail index 4/3,
  # the median error falls as N^-1/4); unrandomized Sobol samples x = 0 and returns +inf.
  - {name: inf_variance, expr: "pow(x[0], -0.75)", exact: 4.0, dims: [1]}
  # Smooth: Owen-scrambled errors are near Gaussian, linearly scrambled (lms) ones are
  # heavy tailed (most replicates far better than the RMSE, a few far worse).
  - {name: smooth, expr: "x[0] * exp(x[0])", exact: 1.0, dims: [1]}
  # A wrong exact value (true integral 0.5): the error plateaus at 1e-4; no slope.
  - {name: wrong_exact, expr: "x[0]", exact: 0.5001, dims: [1]}
  # Every Sobol' dimension up to the tables' end (21201), each with weight a = 0.02.
  - {name: genz_oscillatory, a: 0.02, u: 0.3, dims: [1000, 21201], trials: 8,
     n: [16, 32, 64, 128, 256, 512, 1024]}
fit: {n_min: 64}
expect:
  - {integrand: constant, status: zero_error}
  - {integrand: inf_variance, sampler: random, heavy_tail: true}
  - {integrand: inf_variance, randomize: owen, heavy_tail: true}
  - {integrand: inf_variance, randomize: lms, heavy_tail: true}
  - {integrand: inf_variance, sampler: sobol, randomize: none, status: non_finite}
  - {integrand: smooth, sampler: random, heavy_tail: false}
  - {integrand: smooth, randomize: owen, heavy_tail: false}
  - {integrand: smooth, randomize: owen, slope: [-1.7, -1.3]}
  - {integrand: smooth, randomize: lms, heavy_tail: true}
  - {integrand: wrong_exact, randomize: owen, status: plateau}
  # d = 21201: randomized Sobol' converges; unrandomized Sobol' has not started to by
  # N = 1024 (its early points in late dimensions are poor: a bias of a third of the
  # integral), and in d = 1000 its error stops decreasing.
  - {integrand: genz_oscillatory, randomize: shift, slope_below: -0.25}
  - {integrand: genz_oscillatory, randomize: none, d: 21201, slope_above: -0.3}
  - {integrand: genz_oscillatory, randomize: none, d: 1000, status: plateau}
