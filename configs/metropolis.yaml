# Metropolis sampling (the lecture's fourth way to sample a density, beside inversion,
# rejection and transformation), against direct importance sampling of the same target.
# The target is pi(x) ~ exp(-x^2 / 2) on the real line and the quantity E_pi[x^2] = 1:
#  - a Metropolis chain (one per trial) of N samples after a burn-in: its RMSE still
#    falls as N^-1/2, with the constant of independent sampling inflated by sqrt(IAT),
#    the integrated autocorrelation time (chain_iat in trials.csv / summary.csv);
#  - the step size trades acceptance against correlation: a small step is almost always
#    accepted but crawls (IAT large), a large one is almost always rejected (IAT large
#    again), in between (about 2.4 here) the IAT is smallest (plots/chains_x2_chain_d1.png:
#    IAT against the acceptance rate, five steps from 0.25 to 25);
#  - direct sampling: importance sampling of x^2 pi(x) / sqrt(2 pi) with the normal
#    warp, once with q = pi itself (independent draws from the target: the baseline the
#    inflation is measured against) and once with a wider q (std 1.5).
# mcqcl run configs/metropolis.yaml && mcqcl check results/metropolis
name: metropolis
description: Metropolis-Hastings chains vs direct sampling; the step-size trade-off
seed: 20
trials: 256
n: {powers_of_two: [6, 15]}
fit: {n_min: 1024}
samplers:
  - random
integrands:
  - name: x2_chain             # g = x^2, E_pi[g] = 1, pi = N(0, 1) unnormalized
    expr: "x[0] * x[0]"
    exact: 1.0
    domain: real_line
    estimators:
      - {type: metropolis, target: "exp(-0.5 * x[0] * x[0])", burn_in: 1000,
         proposal: {type: random_walk, step: 0.25}, name: "rw step 0.25 (too small)"}
      - {type: metropolis, target: "exp(-0.5 * x[0] * x[0])", burn_in: 1000,
         proposal: {type: random_walk, step: 0.6}, name: "rw step 0.6"}
      - {type: metropolis, target: "exp(-0.5 * x[0] * x[0])", burn_in: 1000,
         proposal: {type: random_walk, step: 2.4}, name: "rw step 2.4"}
      - {type: metropolis, target: "exp(-0.5 * x[0] * x[0])", burn_in: 1000,
         proposal: {type: random_walk, step: 8.0}, name: "rw step 8"}
      - {type: metropolis, target: "exp(-0.5 * x[0] * x[0])", burn_in: 1000,
         proposal: {type: random_walk, step: 25.0}, name: "rw step 25 (too large)"}
      - {type: metropolis, target: "exp(-0.5 * x[0] * x[0])", burn_in: 1000,
         proposal: {type: independence, warp: normal, std: 1.5},
         name: "independence normal(1.5)"}
  - name: x2_direct            # the same integral, int x^2 pi(x) dx with pi normalized
    expr: "x[0] * x[0] * exp(-0.5 * x[0] * x[0]) / sqrt(2.0 * M_PI)"
    exact: 1.0
    domain: real_line
    estimators:
      - {type: is, warp: normal, name: "iid from pi"}
      - {type: is, warp: normal, std: 1.5, name: "is normal(1.5)"}
expect:
  # RMSE ~ N^-1/2 for the chains and for direct sampling alike
  - {estimator: "rw step 0.25 (too small)", slope: [-0.6, -0.4]}
  - {estimator: "rw step 0.6", slope: [-0.6, -0.4]}
  - {estimator: "rw step 2.4", slope: [-0.6, -0.4]}
  - {estimator: "rw step 8", slope: [-0.6, -0.4]}
  - {estimator: "rw step 25 (too large)", slope: [-0.6, -0.4]}
  - {estimator: "independence normal(1.5)", slope: [-0.6, -0.4]}
  - {estimator: "iid from pi", slope: [-0.6, -0.4]}
  - {estimator: "is normal(1.5)", slope: [-0.6, -0.4]}
  # the constant: (RMSE / RMSE of independent draws)^2 = IAT, i.e. the chain's error is
  # that of independent sampling inflated by sqrt(IAT) (about 1 within the trials' noise)
  - {estimator: "rw step 0.25 (too small)", iat_inflation: [0.7, 1.4], baseline: {estimator: "iid from pi"}}
  - {estimator: "rw step 0.6", iat_inflation: [0.7, 1.4], baseline: {estimator: "iid from pi"}}
  - {estimator: "rw step 2.4", iat_inflation: [0.7, 1.4], baseline: {estimator: "iid from pi"}}
  - {estimator: "rw step 8", iat_inflation: [0.7, 1.4], baseline: {estimator: "iid from pi"}}
  - {estimator: "rw step 25 (too large)", iat_inflation: [0.7, 1.4], baseline: {estimator: "iid from pi"}}
  - {estimator: "independence normal(1.5)", iat_inflation: [0.7, 1.4], baseline: {estimator: "iid from pi"}}
  # the step-size trade-off: (2/pi) arctan(2/step) = 0.92, 0.44, 0.051 accepted; the IAT
  # is smallest in between, large for a step too small (crawls) or too large (sticks)
  - {estimator: "rw step 0.25 (too small)", acceptance: [0.9, 0.94]}
  - {estimator: "rw step 2.4", acceptance: [0.42, 0.46]}
  - {estimator: "rw step 25 (too large)", acceptance: [0.045, 0.057]}
  - {estimator: "rw step 0.25 (too small)", iat: [20, 80]}
  - {estimator: "rw step 2.4", iat: [3, 7]}
  - {estimator: "rw step 25 (too large)", iat: [20, 80]}
