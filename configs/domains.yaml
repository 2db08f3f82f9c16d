# Rules on non-square domains (docs/lecture.md): a tensor Gauss-Legendre rule on the unit
# square carried to the disk, the triangle, the sphere and the hemisphere by a warp, the
# sample f(T(u)) / p(T(u)) (p: the warp's density, 1 / |Jacobian|), beside Monte Carlo
# and scrambled Sobol' through the same warps. A smooth map keeps the rule's geometric
# convergence; a map with a kink (the concentric disk map, folded along the square's
# diagonals, and the cosine hemisphere lifted from it) or a square root at an edge (the
# equal-area triangle map) costs the rule its rate; QMC loses less. About 30 s.
name: domains
description: Gauss rules, MC and QMC through smooth and non-smooth warps.
seed: 17
trials: 16
n: {powers_of_two: [4, 14]}
samplers:
  - {name: random, trials: 64}
  - {name: sobol, randomize: owen}
  # spectral: reaches rounding with a few dozen nodes per axis
  - {name: gauss_legendre, n: [16, 32, 64, 128, 256, 512, 1024, 2048, 4096]}
integrands:
  # int over the unit disk of e^x = 2 pi I_1(1)
  - name: disk
    expr: "exp(x[0])"
    exact: 3.5509993784243625
    domain: disk
    estimators:
      - {type: is, warp: concentric_disk, name: concentric}
      - {type: is, warp: disk_polar, name: polar_sqrt}       # r = sqrt(u0): equal-area
      - name: polar                                          # r = u0: Jacobian 2 pi r
        type: is
        warp: change_of_variables
        uniforms: 2
        map: ["u[0] * cos(2 * M_PI * u[1])", "u[0] * sin(2 * M_PI * u[1])"]
        density: "1.0 / (2 * M_PI * sqrt(x[0] * x[0] + x[1] * x[1]))"
  # the triangle 0 <= x1 <= x0 <= 1: int e^(x0 + x1) = (e - 1)^2 / 2
  - name: triangle
    expr: "exp(x[0] + x[1])"
    exact: 1.4762462210062797
    dims: [2]
    estimators:
      - name: duffy                                          # x1 = u0 u1: polynomial
        type: is
        warp: change_of_variables
        map: ["u[0]", "u[0] * u[1]"]
        density: "1.0 / x[0]"
      - name: triangle_sqrt                                  # equal-area: sqrt(u0)
        type: is
        warp: change_of_variables
        map: ["sqrt(u[0])", "sqrt(u[0]) * u[1]"]
        density: "2.0"
  # the sphere: int e^z = 2 pi (e - 1/e); z = 1 - 2 u0 is smooth
  - name: sphere
    expr: "exp(x[2])"
    exact: 14.76801374576529
    domain: sphere
    estimators:
      - {type: is, warp: uniform_sphere, name: uniform_sphere}
  # the hemisphere: int z e^x = 2 pi I_1(1) (the disk integral, projected)
  - name: hemisphere
    expr: "x[2] * exp(x[0])"
    exact: 3.5509993784243625
    domain: hemisphere
    estimators:
      - {type: is, warp: uniform_hemisphere, name: uniform_hemisphere}   # z = u0
      - {type: is, warp: cosine_hemisphere, name: cosine}                # concentric
fit: {n_min: 64}
expect:
  # the concentric map's kink: the Gauss rule falls to N^-1 (h^2 across a kink)
  - {sampler: gauss_legendre, integrand: disk, estimator: concentric, slope: [-1.2, -0.8]}
  - {sampler: gauss_legendre, integrand: hemisphere, estimator: cosine, slope: [-1.2, -0.8]}
  # smooth maps keep geometric convergence: rounding long before N = 4096 (the sphere's
  # and Duffy's triangle from the first N of the fit window on: no slope, rounding_floor)
  - {sampler: gauss_legendre, integrand: disk, estimator: polar, slope_below: -3}
  - {sampler: gauss_legendre, integrand: hemisphere, estimator: uniform_hemisphere, slope_below: -3}
  - {sampler: gauss_legendre, integrand: sphere, status: rounding_floor}
  - {sampler: gauss_legendre, integrand: triangle, estimator: duffy, status: rounding_floor}
  # the equal-area triangle map's sqrt(u0): algebraic, about N^-3/2
  - {sampler: gauss_legendre, integrand: triangle, estimator: triangle_sqrt, slope: [-1.8, -1.2]}
  # Monte Carlo does not care: N^-1/2 through every warp
  - {sampler: random, slope: [-0.6, -0.4]}
  # scrambled Sobol': about N^-3/2 through smooth maps, less across the kink
  - {sampler: sobol, integrand: disk, estimator: polar, slope: [-1.7, -1.3]}
  - {sampler: sobol, integrand: disk, estimator: concentric, slope: [-1.35, -1.0]}
