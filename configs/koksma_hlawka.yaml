# The Koksma–Hlawka inequality |Q_N - I| <= V_HK(f) D*(P) beside the error it bounds
# (docs/lecture.md): for Genz product families V_HK has a closed form
# (mcqcl.koksma_hlawka), D* is computed exactly while the critical grid has at most
# max_cells cells, else bounded from above on a grid. The bound is valid and loose by
# one to three orders of magnitude, and says nothing about randomized points, whose
# RMSE falls as N^-3/2 while the bound falls as N^-1 (log N)^d at best. About 1 min.
name: koksma_hlawka
kind: koksma_hlawka
description: The Koksma–Hlawka bound beside the measured error.
seed: 3
trials: 6
n: {powers_of_two: [4, 12]}
dims: [2]
samplers:
  - sobol
  - halton
  - {name: sobol, randomize: owen}
  - random
integrands:
  - {name: genz_gaussian, a: 2.0, u: 0.3}
  - {name: genz_continuous, a: 3.0, u: 0.7}
  # a jump off the dyadic lines: V_HK counts it, D* does not see it
  - {name: genz_discontinuous, a: 1.0, u: 0.6}
  # d = 3: the critical grid of N = 2^8, 2^9 points outgrows max_cells: D* bounded
  - {name: genz_product_peak, a: 2.0, u: 0.5, dims: [3], n: {powers_of_two: [4, 9]}}
max_cells: 33554432   # exact D* up to this critical grid (d = 2: N <= 2^12)
bound_cells: 2097152  # beyond it, the upper bound on a grid of 127^3 cells (d = 3)
fit: {n_min: 64}
expect:
  - {bound_holds: true}
  # loose: the bound is at least 3x the error of every cell at every N ...
  - {ratio_above: 3}
  # ... and by orders of magnitude for scrambled Sobol on a smooth integrand, whose
  # RMSE falls faster than the bound: the bound says nothing about randomized error
  - {sampler: sobol, randomize: owen, integrand: genz_gaussian, ratio_above: 25}
  - {sampler: sobol, randomize: owen, integrand: genz_gaussian, quantity: bound, slope_above: -1.0}
  - {sampler: sobol, randomize: none, integrand: genz_gaussian, quantity: star, slope: [-1.1, -0.75]}
  - {sampler: sobol, randomize: owen, integrand: genz_gaussian, quantity: error, slope: [-1.8, -1.3]}
  - {sampler: random, integrand: genz_gaussian, quantity: error, slope: [-0.65, -0.35]}
  - {sampler: random, integrand: genz_gaussian, quantity: star, slope: [-0.6, -0.4]}
