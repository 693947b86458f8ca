# The paper's drained triaxial test with crushable grains at paper scale: a
# 20 mm x 40 mm specimen of 2929 spheres of 1-3 mm, Table 2's material and
# breakage parameters (sigma_lim_0 = 500 MPa, m = 10, d_lim = 0.25 d_min),
# e = 0.63 after generation (no breakage while the radii grow), sigma_3 =
# 1 MPa (change the three `stress` values for 50 kPa ... 2 MPa), sheared to
# 30 % axial strain at inertial number 1e-3. Fragments by the direct filling method: 14 Apollonian daughters, 47.6 % of each parent's volume and mass lost.
# This file and triaxial_expansion.yaml differ only in the layout's `type`.
# theta_0 = 7 deg is a first calibration at 1 MPa (the paper gives none):
# tools/calibrate_theta0.py on the unbreakable run triaxial_nobreak_1MPa.yaml
# puts 38 % of the grains (Table 4's broken originals at 1 MPa) at their
# strength there; with breakage far fewer originals break (docs/validation.md,
# "Paper scale with breakage, 1 MPa"). Fragments pressed past their centre into a
# grain are removed as fines (breakage.engulfed, docs/user-guide.md).
# About 9 minutes on one core (docs/validation.md); run outside the test suite.
# Run: frmdem run examples/triaxial_dfm.yaml
name: triaxial_dfm
seed: 7

material:                          # Table 2
  density: 2790 kg/m^3
  shear_modulus: 0.08 GPa
  poisson_ratio: 0.3
  friction: 0.57
  restitution: 0.5

gravity: [0, 0, 0]                 # negligible against the confining stress

particles:
  generate:
    count: 2929                    # Table 2; gives e = 0.63 at full size in 20 mm x 40 mm for this grading
    grading:
      sizes:   [1 mm, 1.5 mm, 2 mm, 2.5 mm, 3 mm]
      passing: [0 %, 20 %, 45 %, 75 %, 100 %]
    scale: 0.65                    # placed small and loose, then grown in the first stage
    region: {shape: cylinder, radius: 10 mm, z_min: 0 mm, z_max: 40 mm}

boundaries:
  - {name: bottom, type: platen, point: [0, 0, 0], normal: [0, 0, 1], friction: 0.2, area_from: wall}
  - {name: top, type: platen, point: [0, 0, 40 mm], normal: [0, 0, -1], friction: 0.2, area_from: wall}
  - {name: wall, type: servo_cylinder, radius: 10 mm, friction: 0.2, height_between: "bottom, top"}

specimen: {bottom: bottom, top: top, lateral: wall}

breakage:
  criterion:
    type: max_contact_force
    sigma_lim_0: 500 MPa           # Table 2
    weibull_modulus: 10            # Table 2
    d_0: 2 mm
    theta_0: 7 deg                 # first calibration at 1 MPa (see the header)
    d_lim_fraction: 0.25           # Table 2: d_lim = 0.25 d_min
  layout: {type: dfm}
  min_age: 0.1 ms                  # a daughter waits this long before it may break again

protocol:
  - name: generate                 # grow the radii to the target void ratio, walls fixed
    friction: 0.1
    wall_friction: 0               # no friction locked into the walls while the grains grow
    local_damping: 0.3
    boundaries:
      wall: {mode: fixed}
    grow: {void_ratio: 0.63, steps: 20000}
    stop: {steps: 50000, settled: {kinetic_energy: 1e-11 J, after: 0 s}}
    output: {every: 2 ms}
  - name: consolidate              # isotropic to sigma_3 with both servos
    local_damping: 0.3
    boundaries:
      top: {mode: servo, stress: 1 MPa}
      wall: {mode: servo, stress: 1 MPa}
    stop: {time: 0.2 s, settled: {stress: 0.01, unbalanced_force: 0.01, after: 5 ms}}
    output: {every: 1 ms}
  - name: shear                    # drained: top platen at constant rate, sigma_3 held
    inertial_number: 1e-3
    boundaries:
      wall: {mode: servo, stress: 1 MPa, integral_max_velocity: 0.5 m/s}  # follows a widening specimen past max_velocity
    stop: {time: 2 s, axial_strain: 30.2 %}
    output: {every: 0.25 ms, vtk_every: 10 ms}

output:
  max_overlap: 1.0               # G = 0.08 GPa at 1 MPa: strong chains press grains a third of a radius deep;
                                 # only an original pressed past its centre stops the run
