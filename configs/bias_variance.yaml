# Error = bias^2 + variance: two biased but consistent estimators (docs/lecture.md).
# Self-normalized importance sampling is biased by O(1/N), so its bias^2 falls as N^-2
# and never shows in the MSE (N^-1). The density estimate in a shrinking ball
# r_N = r_0 N^-alpha (progressive photon mapping) trades bias^2 ~ N^-4 alpha against
# variance ~ N^-(1 - d alpha): the MSE falls fastest, as N^-4/(d+4), at alpha = 1/(d+4).
# About 40 s on 2 cores.
name: bias_variance
kind: bias_variance
description: Bias^2, variance and MSE of SNIS and of a density estimate with a shrinking radius.
seed: 11
trials: 256
n: {powers_of_two: [6, 15]}
sampler: random
fit: {n_min: 256}
estimators:
  # E_pi[x] for pi(x) ~ exp(-20 x) on [0, 1] with uniform proposals: the bias is resolved
  # (|bias| > 2 se) only while N < (c sqrt(T) / 2 s)^2, hence the many trials.
  - {name: snis, type: snis, target: "exp(-20*x[0])", g: "x[0]", trials: 4096,
     n: {powers_of_two: [4, 14]}, fit: {n_min: 128}}
  # the standard normal density at 0; alpha = 0.2 = 1/(d+4) is optimal in d = 1
  - {name: density1, type: density, d: 1, point: [0.0], radius: 1.5,
     radius_exponent: [0.1, 0.2, 0.35, 0.5, 0.7]}
  # d = 2: alpha = 1/6 is optimal, and alpha must stay below 1/d = 0.5
  - {name: density2, type: density, d: 2, point: [0.0, 0.0], radius: 1.5,
     radius_exponent: [0.08, 0.1667, 0.3, 0.4]}
expect:
  - {estimator: snis, component: bias2, slope: [-2.5, -1.6]}
  - {estimator: snis, component: variance, slope: [-1.1, -0.9]}
  - {estimator: snis, component: mse, slope: [-1.1, -0.9]}
  # d = 1: bias^2 at -4 alpha, variance at -(1 - alpha); MSE the slower of the two
  - {estimator: density1_a0.1, component: mse, slope: [-0.55, -0.3]}
  - {estimator: density1_a0.2, component: mse, slope: [-0.85, -0.65]}
  - {estimator: density1_a0.5, component: mse, slope: [-0.6, -0.4]}
  - {estimator: density1_a0.7, component: variance, slope: [-0.4, -0.2]}
  # the optimum: the MSE falls faster at alpha = 0.2 than at any other alpha of d = 1
  - {estimator: density1_a0.2, component: mse, slope_below: -0.65}
  - {estimator: density2_a0.1667, component: mse, slope: [-0.75, -0.55]}
  - {estimator: density2_a0.4, component: variance, slope: [-0.3, -0.1]}
