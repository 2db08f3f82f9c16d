# A Veach-style MIS scene (Veach 1997, fig. 9.2; issue 7): four glossy plates of
# normalized Phong exponents 2000, 300, 50 and 8 (the image's rows, top to bottom), each
# under a row of four sphere lights of radii 0.01, 0.03, 0.1 and 0.3 (columns, left to
# right) of equal power (radiance 0.02 / r^2), seen from above. BSDF sampling wins where
# a sharp lobe meets a large light (top right), light sampling where a broad lobe meets a
# small light (bottom left), MIS in both. The study follows two shading points, one of
# each kind (references estimated: no closed form); the image is what
# `python -m mcqcl.scene figures configs/rendering_veach.yaml docs --tiles 4x4` renders.
# Sixteen lights: light sampling takes 32 uniforms, MIS 34, so this study takes a couple
# of minutes on two cores (configs/rendering.yaml is the quick one).
name: rendering_veach
seed: 11
trials: 32
n: {powers_of_two: [4, 12]}
samplers:
  - random
  - {name: sobol, randomize: owen}
integrands:
  # ---- the sharp plate (exponent 2000) under the largest light: BSDF sampling wins
  - &sharp
    name: sharp_big/bsdf
    strategy: bsdf
    reference: {n: 262144, trials: 8}
    scene: &veach
      point: {position: [1.5, 0.75, 0.0], normal: [0.0, 0.0, 1.0], plate: 0}
      image: {width: 128, height: 64, x: [-2.0, 2.0], y: [-1.0, 1.0]}
      bsdf: {type: phong, albedo: 0.9, exponent: [2000.0, 300.0, 50.0, 8.0]}
      lights:
        # plate 0 (exponent 2000): one light of each radius above it
        - {type: sphere, center: [-1.5, 0.75, 1.0], radius: 0.01, radiance: 200}
        - {type: sphere, center: [-0.5, 0.75, 1.0], radius: 0.03, radiance: 22.2222}
        - {type: sphere, center: [0.5, 0.75, 1.0], radius: 0.1, radiance: 2}
        - {type: sphere, center: [1.5, 0.75, 1.0], radius: 0.3, radiance: 0.222222}
        # plate 1 (exponent 300)
        - {type: sphere, center: [-1.5, 0.25, 1.0], radius: 0.01, radiance: 200}
        - {type: sphere, center: [-0.5, 0.25, 1.0], radius: 0.03, radiance: 22.2222}
        - {type: sphere, center: [0.5, 0.25, 1.0], radius: 0.1, radiance: 2}
        - {type: sphere, center: [1.5, 0.25, 1.0], radius: 0.3, radiance: 0.222222}
        # plate 2 (exponent 50)
        - {type: sphere, center: [-1.5, -0.25, 1.0], radius: 0.01, radiance: 200}
        - {type: sphere, center: [-0.5, -0.25, 1.0], radius: 0.03, radiance: 22.2222}
        - {type: sphere, center: [0.5, -0.25, 1.0], radius: 0.1, radiance: 2}
        - {type: sphere, center: [1.5, -0.25, 1.0], radius: 0.3, radiance: 0.222222}
        # plate 3 (exponent 8)
        - {type: sphere, center: [-1.5, -0.75, 1.0], radius: 0.01, radiance: 200}
        - {type: sphere, center: [-0.5, -0.75, 1.0], radius: 0.03, radiance: 22.2222}
        - {type: sphere, center: [0.5, -0.75, 1.0], radius: 0.1, radiance: 2}
        - {type: sphere, center: [1.5, -0.75, 1.0], radius: 0.3, radiance: 0.222222}
  - {<<: *sharp, name: sharp_big/light, strategy: light}
  - {<<: *sharp, name: sharp_big/mis_balance, strategy: mis_balance}
  - {<<: *sharp, name: sharp_big/mis_power, strategy: mis_power}
  # ---- the broad plate (exponent 8) under the smallest light: light sampling wins
  - &broad
    <<: *sharp
    name: broad_small/bsdf
    scene:
      <<: *veach
      point: {position: [-1.5, -0.75, 0.0], normal: [0.0, 0.0, 1.0], plate: 3}
  - {<<: *broad, name: broad_small/light, strategy: light}
  - {<<: *broad, name: broad_small/mis_balance, strategy: mis_balance}
  - {<<: *broad, name: broad_small/mis_power, strategy: mis_power}
fit: {n_min: 64}
targets: [1.0e-2, 1.0e-3]
