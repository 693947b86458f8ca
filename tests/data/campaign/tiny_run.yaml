# A tiny crushable specimen for the campaign test: 366 spheres of 1-3 mm in
# 10 mm x 20 mm, grown to e = 0.63, consolidated, sheared to 30 % at
# inertial number 2e-3 (twice the quasi-static rate: a smoke test of the
# campaign machinery, not a measurement). Only grains of 1.6 mm and more
# break, so the daughters never do.
name: tiny
seed: 3
material: {density: 2790 kg/m^3, shear_modulus: 0.08 GPa, poisson_ratio: 0.3, friction: 0.57, restitution: 0.5}
gravity: [0, 0, 0]
particles:
  generate:
    count: 366
    grading: {sizes: [1 mm, 1.5 mm, 2 mm, 2.5 mm, 3 mm], passing: [0 %, 20 %, 45 %, 75 %, 100 %]}
    scale: 0.65
    region: {shape: cylinder, radius: 5 mm, z_min: 0 mm, z_max: 20 mm}
boundaries:
  - {name: bottom, type: platen, point: [0, 0, 0], normal: [0, 0, 1], friction: 0.2, area_from: wall}
  - {name: top, type: platen, point: [0, 0, 20 mm], normal: [0, 0, -1], friction: 0.2, area_from: wall}
  - {name: wall, type: servo_cylinder, radius: 5 mm, friction: 0.2, height_between: "bottom, top"}
specimen: {bottom: bottom, top: top, lateral: wall}
breakage:
  criterion: {type: max_contact_force, sigma_lim_0: 500 MPa, weibull_modulus: 10, d_0: 2 mm, theta_0: 3 deg, d_lim: 1.6 mm}
  layout: {type: expansion}
  min_age: 0.1 ms
protocol:
  - name: generate
    friction: 0.1
    wall_friction: 0
    local_damping: 0.3
    boundaries:
      wall: {mode: fixed}
    grow: {void_ratio: 0.63, steps: 8000}
    stop: {steps: 20000, settled: {kinetic_energy: 1e-11 J, after: 0 s}}
    output: {every: 2 ms}
  - name: consolidate
    local_damping: 0.3
    boundaries:
      top: {mode: servo, stress: 100 kPa}
      wall: {mode: servo, stress: 100 kPa}
    stop: {time: 0.1 s, settled: {stress: 0.01, unbalanced_force: 0.01, after: 2 ms}}
    output: {every: 1 ms}
  - name: shear
    inertial_number: 2e-3
    boundaries:
      wall: {mode: servo, stress: 100 kPa}
    stop: {time: 1 s, axial_strain: 30.2 %}
    output: {every: 0.2 ms, vtk_every: 20 ms}
output: {vtk: false, max_overlap: 0.8}
