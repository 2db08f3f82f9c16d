# The README's quickstart: four samplers, three integrands, d = 2 and 8.
name: quickstart
seed: 2026
trials: 32                       # independent randomizations per cell
n: {powers_of_two: [4, 16]}      # or an explicit list, e.g. n: [16, 64, 256]
dims: [2, 8]
samplers:
  # Plain MC is cheap, and on the peaky d = 8 Gaussian (relative std ~16 per sample)
  # the slope of a 32-trial RMSE wanders by +-0.06 from seed to seed: 256 trials pin it.
  - {name: random, trials: 256}
  - jittered
  - {name: halton, randomize: permute_digits}
  - {name: sobol, randomize: owen}
integrands:
  - {name: genz_gaussian, a: 5.0, u: 0.5}
  - {name: genz_product_peak, a: 5.0, u: 0.5}
  - {name: wave, expr: "1.0 + cos(2*M_PI*x[0]) * x[1]", exact: 1.0, dims: [2, 8]}
fit: {n_min: 64}                 # asymptotic window for slopes (optional)
expect:
  - {sampler: random, slope: [-0.56, -0.44]}
  - {sampler: sobol, integrand: genz_gaussian, d: 2, slope_below: -1.2}
