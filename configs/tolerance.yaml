# Integrate to a tolerance (docs/integrate.md): every cell runs every stopping criterion
# its sampler admits -- clt and mc_guaranteed on iid points, rqmc_t on any randomized
# sampler -- at each tolerance, 20 times with independent randomizations, and the report
# shows coverage (how often the true error was within the tolerance; nominal 99 %) and
# the measured n and seconds. What the theory promises, and where it does not:
# - smooth, kink, discontinuous: finite variance; the criteria should cover (clt and
#   rqmc_t asymptotically, mc_guaranteed for kurtosis below its bound);
# - heavy: (1 - x0)^-0.8 has infinite variance: clt's sample variance is too small most
#   of the time and its coverage falls far below nominal (the known failure, shown, not
#   hidden); mc_guaranteed's kurtosis bound fails too, and rqmc_t's replicate means are
#   heavy-tailed as well.
# Expectations on coverage are not part of 'expect' yet (it checks slopes only): read
# tolerance_summary.csv's below_nominal column.
name: tolerance
seed: 2026
trials: 4
n: [1024, 4096]                  # a small convergence ladder beside the tolerance runs
dims: [2, 8]
samplers:
  - random
  - {name: sobol, randomize: owen}
  - {name: lattice, randomize: shift}
integrands:
  - {name: genz_gaussian, a: 1.0, u: 0.5}        # smooth
  - {name: genz_continuous, a: 1.0, u: 0.5}      # kink
  - {name: genz_discontinuous, a: 0.5, u: 0.5}   # discontinuous
  # infinite variance; it depends on x0 alone, so d = 8 would repeat d = 2
  - {name: heavy, expr: "pow(1.0 - x[0], -0.8)", exact: 5.0, dims: [2]}
tolerances:
  absolute: [2.0e-2]
  relative: [1.0e-2]
  alpha: 0.01
  replications: 16               # rqmc_t's independent randomizations per run
  n_max: 4194304                 # 2^22 samples per run at most (stopped_by: n_max)
replications_of_run: 20
