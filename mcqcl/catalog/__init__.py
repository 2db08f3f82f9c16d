"""The catalogue: samplers, randomizations, integrand families, expressions,
domains and warps, estimators, scenes and quadrature rules -- their data and
what they mean to theory (smoothness, family, randomization kind)."""
