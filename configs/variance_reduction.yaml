# Variance reduction, the lecture's points, each a row of variance.csv (ratio to plain MC
# with a 95% bootstrap interval, and the efficiency 1 / (variance x time)):
#  - a pdf proportional to f has zero variance (cosine sampling of cos(theta) gives pi);
#  - importance sampling does not always help: a badly chosen pdf increases the variance
#    (power(-0.5) for 3x^2) or makes it infinite (exponential rate 2.5 for e^-t);
#  - MIS combines the strengths of two pdfs (a cosine lobe plus a narrow highlight);
#  - control variates help when g is close to f (variance ratio ~ 1 - rho^2);
#  - antithetic variates help a monotone f;
#  - stratified (jittered) and Latin hypercube sampling against plain MC.
# mcqcl run configs/variance_reduction.yaml && mcqcl check results/variance_reduction
name: variance_reduction
description: importance sampling, MIS, control and antithetic variates, stratification
seed: 7
trials: 64
n: {powers_of_two: [4, 14]}
samplers:
  - random
  - {name: sobol, randomize: owen}
integrands:
  - name: cos_theta
    expr: "x[2]"
    domain: hemisphere
    exact: 3.141592653589793
    estimators:
      - mc
      - {type: is, warp: cosine_hemisphere}
  - name: lobe
    # cos(theta) plus a narrow highlight around the normal: 10 exp(200 (cos(theta) - 1));
    # int = pi + 10 * 2 pi (1 - e^-200) / 200 = 1.1 pi
    expr: "x[2] + 10.0 * exp(200.0 * (x[2] - 1.0))"
    domain: hemisphere
    exact: 3.4557519189487724
    estimators:
      - mc
      - {type: is, warp: cosine_hemisphere}
      - {type: is, warp: cone, cos_theta_max: 0.98, name: "is:cone (misses f outside)"}
      - {type: mis, strategies: [{warp: cosine_hemisphere}, {warp: cone, cos_theta_max: 0.98}], heuristic: balance}
      - {type: mis, strategies: [{warp: cosine_hemisphere}, {warp: cone, cos_theta_max: 0.98}], heuristic: power}
  - name: three_x2
    expr: "3.0 * x[0] * x[0]"
    exact: 1.0
    dims: [1]
    estimators:
      - mc
      - {type: is, warp: power, exponent: 2.0, name: "is:p=3x^2 (proportional)"}
      - {type: is, warp: power, exponent: 1.0, name: "is:p=2x (close)"}
      - {type: is, warp: power, exponent: -0.5, name: "is:p=x^-1/2/2 (bad)"}
      - antithetic
  - name: exp_half_line
    expr: "exp(-x[0])"
    domain: half_line
    exact: 1.0
    estimators:
      - {type: is, warp: exponential, rate: 1.0, name: "is:rate 1 (proportional)"}
      - {type: is, warp: exponential, rate: 0.5, name: "is:rate 0.5 (finite variance)"}
      - {type: is, warp: exponential, rate: 2.5, name: "is:rate 2.5 (infinite variance)"}
  - name: exp2
    expr: "exp(x[0] + x[1])"
    exact: 2.9524924420125593
    dims: [2]
    estimators:
      - mc
      - {type: control_variate, g: {expr: "1.0 + x[0] + x[1]", exact: 2.0}, coefficient: optimal}
      - {type: control_variate, g: {expr: "1.0 + x[0] + x[1]", exact: 2.0}, coefficient: cross}
      - {type: control_variate, g: {expr: "x[0] * x[1]", exact: 0.25}, coefficient: optimal, name: "cv:optimal (g = x0 x1)"}
      - antithetic
dims: [1, 2]
expect:
  - {sampler: random, integrand: three_x2, estimator: mc, slope: [-0.6, -0.4]}
  - {sampler: random, integrand: exp2, estimator: "cv:optimal", slope: [-0.6, -0.4]}
  - {sampler: sobol, integrand: cos_theta, estimator: mc, slope_below: -1.2}
  - {sampler: random, integrand: lobe, estimator: "mis_power:cosine_hemisphere+cone(cos_theta_max=0.98)", slope: [-0.6, -0.4]}
  # The lecture's points as verdicts: a pdf proportional to f is exact, a pdf with a hole
  # is biased (the error plateaus), and a pdf with too light a tail has infinite variance.
  - {integrand: cos_theta, estimator: "is:cosine_hemisphere", status: zero_error}
  - {integrand: three_x2, estimator: "is:p=3x^2 (proportional)", status: [zero_error, rounding_floor]}
  - {integrand: lobe, estimator: "is:cone (misses f outside)", status: plateau}
  - {sampler: random, integrand: exp_half_line, estimator: "is:rate 2.5 (infinite variance)", heavy_tail: true}
  - {sampler: random, integrand: exp_half_line, estimator: "is:rate 0.5 (finite variance)", heavy_tail: false}
