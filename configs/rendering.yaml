# Rendering-style integrands (issue 7): reflected radiance at a shading point under one
# light, estimated by BSDF sampling, light sampling and MIS (balance and power
# heuristics), on plain Monte Carlo and Owen-scrambled Sobol. Every scene here has an
# analytic reference. A scene integrand has a fixed dimension (the uniforms one sample of
# its strategy uses: 2 for bsdf and light, 4 for MIS), so the study's dims do not apply.
# Each scene's `image` (a plane of shading points seen from above) is what
# `python -m mcqcl.scene figures configs/rendering.yaml docs` renders.
name: rendering
description: >-
  BSDF, light and MIS sampling of analytic direct-lighting scenes: sphere light above a
  Lambertian point, facing disk light on the axis, rectangle light (Lambert's polygon
  formula), and the disk light half hidden by a rectangle through the axis.
seed: 7
trials: 32
n: {powers_of_two: [4, 14]}
samplers:
  - {name: random, trials: 128}   # plain MC: more trials (BSDF sampling hits rarely at small N)
  - {name: sobol, randomize: owen}
integrands:
  # ---- a sphere light (radius 0.5, radiance 4) above a Lambertian plane (albedo 0.8)
  - &sphere
    name: sphere/bsdf
    strategy: bsdf
    scene: &sphere_scene
      point: {position: [0.0, 0.0, 0.0], normal: [0.0, 0.0, 1.0]}
      image: {width: 96, height: 96, x: [-2.0, 2.0], y: [-2.0, 2.0]}
      bsdf: {type: lambert, albedo: 0.8}
      lights:
        - {type: sphere, center: [0.4, 0.3, 1.2], radius: 0.5, radiance: 4.0}
  - {<<: *sphere, name: sphere/light, strategy: light}
  - {<<: *sphere, name: sphere/mis_balance, strategy: mis_balance}
  - {<<: *sphere, name: sphere/mis_power, strategy: mis_power}
  # ---- a facing disk light on the point's normal
  - &disk
    name: disk/bsdf
    strategy: bsdf
    scene:
      point: {position: [0.0, 0.0, 0.0], normal: [0.0, 0.0, 1.0]}
      image: {width: 96, height: 96, x: [-2.0, 2.0], y: [-2.0, 2.0]}
      bsdf: {type: lambert, albedo: 0.8}
      lights:
        - {type: disk, center: [0.0, 0.0, 1.0], normal: [0.0, 0.0, -1.0], radius: 0.6,
           radiance: 4.0}
  - {<<: *disk, name: disk/light, strategy: light}
  - {<<: *disk, name: disk/mis_balance, strategy: mis_balance}
  - {<<: *disk, name: disk/mis_power, strategy: mis_power}
  # ---- a rectangle light, off axis, facing down
  - &quad
    name: quad/bsdf
    strategy: bsdf
    scene:
      point: {position: [0.0, 0.0, 0.0], normal: [0.0, 0.0, 1.0]}
      image: {width: 96, height: 96, x: [-2.0, 2.0], y: [-2.0, 2.0]}
      bsdf: {type: lambert, albedo: 0.8}
      lights:
        - {type: quad, corner: [-0.2, -0.5, 1.0], edge1: [0.0, 1.0, 0.0],
           edge2: [1.2, 0.0, 0.0], radiance: 4.0}
  - {<<: *quad, name: quad/light, strategy: light}
  - {<<: *quad, name: quad/mis_balance, strategy: mis_balance}
  - {<<: *quad, name: quad/mis_power, strategy: mis_power}
  # ---- the disk light with its x > 0 half hidden by a rectangle through the axis
  - &half
    name: half_occluded/bsdf
    strategy: bsdf
    scene:
      point: {position: [0.0, 0.0, 0.0], normal: [0.0, 0.0, 1.0]}
      image: {width: 96, height: 96, x: [-2.0, 2.0], y: [-2.0, 2.0]}
      bsdf: {type: lambert, albedo: 0.8}
      lights:
        - {type: disk, center: [0.0, 0.0, 1.0], normal: [0.0, 0.0, -1.0], radius: 0.6,
           radiance: 4.0}
      occluders:
        - {type: quad, corner: [0.0, -1.0, 0.5], edge1: [1.0, 0.0, 0.0],
           edge2: [0.0, 2.0, 0.0]}
  - {<<: *half, name: half_occluded/light, strategy: light}
  - {<<: *half, name: half_occluded/mis_balance, strategy: mis_balance}
  - {<<: *half, name: half_occluded/mis_power, strategy: mis_power}
fit: {n_min: 256}
targets: [1.0e-2, 1.0e-3, 1.0e-4]
expect:
  # Plain MC: N^-1/2 for every strategy and scene.
  - {sampler: random, slope: [-0.6, -0.4]}
  # Scrambled Sobol. Light sampling of an unoccluded sphere or quad light is smooth in
  # the uniforms (N^-3/2 in theory); the disk's concentric map has kinks along its
  # diagonals (theory N^-1, measured ~N^-1.25); the half-occluded disk converges like
  # the disk although theory treats a shadow edge as a jump, because this edge through
  # the axis is the line u0 = 1/2 of the concentric disk map.
  - {sampler: sobol, integrand: sphere/light, slope_below: -1.1}
  - {sampler: sobol, integrand: disk/light, slope_below: -1.1}
  - {sampler: sobol, integrand: quad/light, slope_below: -1.1}
  - {sampler: sobol, integrand: half_occluded/light, slope_below: -1.1}
  # BSDF sampling sees the light's outline as a discontinuity in the two uniforms:
  # N^-3/4 asymptotically (Owen 1997), steeper before.
  - {sampler: sobol, integrand: sphere/bsdf, slope: [-1.1, -0.6]}
  - {sampler: sobol, integrand: disk/bsdf, slope: [-1.1, -0.6]}
  - {sampler: sobol, integrand: quad/bsdf, slope: [-1.1, -0.6]}
  - {sampler: sobol, integrand: half_occluded/bsdf, slope: [-1.1, -0.6]}
