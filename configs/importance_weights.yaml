# Importance weights you can trust (issue 21, docs/estimators.md): int exp(-t^2/4) dt over
# the real line (2 sqrt(pi)) with a unit normal proposal, whose tails are lighter than the
# integrand's: the weights f/p = sqrt(2 pi) exp(t^2/4) are unbounded and their variance is
# infinite. Unscrambled Sobol and Halton start at u = 0, which the normal warp maps to
# t = -38.5 (pdf ~2e-322, a true subnormal): one weight of ~1e161 swamps the sum, and the
# Pareto k-hat of the weights flags it (status unreliable_weights). Random and scrambled
# points miss that corner; their weights' tail is Pareto with k = 1/2 (k-hat ~0.48, the
# edge of infinite variance: no flag, but the error's spread is heavy-tailed). A wider
# normal, a Cauchy and a defensive mixture (one-sample MIS with a wide component, or
# `defensive: 0.1` with the default Cauchy component) bound the weights; Pareto smoothing
# (`smooth: psis`) makes the corner's estimates finite but not right at these N.
# mcqcl run configs/importance_weights.yaml && mcqcl check results/importance_weights
name: importance_weights
description: weight diagnostics (Kish ESS, max share, Pareto k-hat) for light and heavy-tailed proposals
seed: 7
trials: 16
n: {powers_of_two: [4, 14]}
samplers:
  - random
  - {name: sobol, randomize: owen}
  - sobol
  - halton
integrands:
  - name: gauss_real_line
    expr: "exp(-0.25 * x[0] * x[0])"
    domain: real_line
    exact: 3.5449077018110318
    estimators:
      - {type: is, warp: normal, name: "is:normal (light tails)"}
      - {type: is, warp: normal, std: 2.0, name: "is:normal std 2 (heavier tails)"}
      - {type: is, warp: change_of_variables, map: "tan(M_PI * (u[0] - 0.5))",
         density: "1.0 / (M_PI * (1.0 + x[0] * x[0]))", name: "is:cauchy"}
      - {type: mis, mode: one_sample, heuristic: balance, name: "defensive mixture",
         strategies: [{warp: normal}, {warp: normal, std: 4.0}]}
      # the light-tailed proposal with a Cauchy component of weight 0.1: f/q <= 59.4
      - {type: is, warp: normal, defensive: 0.1, name: "is:normal+defensive(0.1)"}
      # the light-tailed proposal, Pareto-smoothed (biased but consistent); k-hat stays
      # what the raw weights say, so the corner's cells stay unreliable_weights
      - {type: is, warp: normal, smooth: psis, name: "is:normal+psis (smoothed)"}
dims: [1]
expect:
  - {sampler: sobol, randomize: none, estimator: "is:normal (light tails)", status: unreliable_weights}
  - {sampler: halton, randomize: none, estimator: "is:normal (light tails)", status: unreliable_weights}
  - {estimator: "is:normal std 2 (heavier tails)", status: [ok, pre_asymptotic, zero_error, rounding_floor]}
  - {estimator: "is:cauchy", status: [ok, pre_asymptotic]}
  - {estimator: "defensive mixture", status: [ok, pre_asymptotic, below_theory]}   # one-sample MIS: a jump in u
  - {estimator: "is:normal+defensive(0.1)", status: [ok, pre_asymptotic, below_theory]}
  - {sampler: sobol, randomize: none, estimator: "is:normal+psis (smoothed)", status: unreliable_weights}
  - {sampler: halton, randomize: none, estimator: "is:normal+psis (smoothed)", status: unreliable_weights}
  - {sampler: random, estimator: "is:normal+psis (smoothed)", status: [ok, pre_asymptotic, below_theory]}
  - {sampler: sobol, randomize: owen, estimator: "is:normal+psis (smoothed)", status: [ok, pre_asymptotic, below_theory]}
