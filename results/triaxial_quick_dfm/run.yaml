# The paper's drained triaxial test with crushable grains, on a small specimen
# (14 mm x 28 mm, ~1000 spheres of 1-3 mm): generate to e = 0.63 (no breakage
# while the radii grow), consolidate to sigma_3 = 100 kPa, shear to 30 % axial
# strain at inertial number 1e-3, grains breaking by the maximum contact force
# criterion into expansion-method fragments (volume and mass conserved).
# The README's default run with `type: dfm` in place of `type: expansion`
# and `output.max_overlap: 1.0` (below).
# The README's default run: about 3.5 minutes on 2 cores. To stay quick it
# breaks only grains of 1 mm and more (d_lim: 1 mm; Table 2's 0.25 d_min
# lets fragments reach 37 um and the time step fall 9x, docs/validation.md)
# and lets daughters settle 0.1 ms before they may break again.
# Run: frmdem run examples/triaxial_quick_expansion.yaml
name: triaxial_quick_dfm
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
    count: 1005                    # gives e = 0.63 at full size in 14 mm x 28 mm for this grading
    grading:
      sizes:   [1 mm, 1.5 mm, 2 mm, 2.5 mm, 3 mm]
      passing: [0 %, 20 %, 45 %, 75 %, 100 %]
    scale: 0.65                    # placed small and loose, then grown in the first stage
    region: {shape: cylinder, radius: 7 mm, z_min: 0 mm, z_max: 28 mm}

boundaries:
  - {name: bottom, type: platen, point: [0, 0, 0], normal: [0, 0, 1], friction: 0.2, area_from: wall}
  - {name: top, type: platen, point: [0, 0, 28 mm], normal: [0, 0, -1], friction: 0.2, area_from: wall}
  - {name: wall, type: servo_cylinder, radius: 7 mm, friction: 0.2, height_between: "bottom, top"}

specimen: {bottom: bottom, top: top, lateral: wall}

breakage:
  criterion:
    type: max_contact_force
    sigma_lim_0: 500 MPa           # Table 2
    weibull_modulus: 10            # Table 2
    d_0: 2 mm
    theta_0: 3 deg                 # calibration (the paper gives none); see docs/validation.md
    d_lim: 1 mm                    # Table 2 says 0.25 d_min; 1 mm keeps this quick run quick (see the header)
  layout: {type: dfm}
  min_age: 0.1 ms                  # a daughter waits this long before it may break again

protocol:
  - name: generate                 # grow the radii to the target void ratio, walls fixed
    friction: 0.1
    wall_friction: 0               # no friction locked into the walls while the grains grow
    local_damping: 0.3
    boundaries:
      wall: {mode: fixed}
    grow: {void_ratio: 0.63, steps: 15000}
    stop: {steps: 40000, settled: {kinetic_energy: 1e-11 J, after: 0 s}}
    output: {every: 2 ms}
  - name: consolidate              # isotropic to sigma_3 with both servos
    local_damping: 0.3
    boundaries:
      top: {mode: servo, stress: 100 kPa}
      wall: {mode: servo, stress: 100 kPa}
    stop: {time: 0.2 s, settled: {stress: 0.01, unbalanced_force: 0.01, after: 5 ms}}
    output: {every: 1 ms}
  - name: shear                    # drained: top platen at constant rate, sigma_3 held
    inertial_number: 1e-3
    boundaries:
      wall: {mode: servo, stress: 100 kPa}
    stop: {time: 2 s, axial_strain: 30.2 %}
    output: {every: 0.25 ms, vtk_every: 10 ms}

output:
  max_overlap: 1.0               # at 0.8 this run stopped in 5 of 6 rounding variants (neighbour order, re-sort
                                 # interval): DFM daughters keep their parent's indentation (docs/validation.md)
