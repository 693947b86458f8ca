# One 2 mm sphere crushed between two platens: the single-particle check of
# the max_contact_force criterion. The top platen comes down at 1 cm/s until
# the sphere's largest contact force reaches F' = sigma_lim pi R^2 sin^2(theta_0)
# (Eqs. 4, 7) and it breaks into the 14 DFM daughters; the stage ends at that
# event. With a fixed strength (scatter: none) at d = d_0, sigma_lim is
# sigma_lim_0, so F' = 500 MPa x pi x (1 mm)^2 x sin^2(3 deg) = 4.302 N.
# summary.json's breakage.first_event.value is the force at breakage,
# events.csv has the whole record. A few seconds.
# Run: frmdem run examples/crush_single.yaml
name: crush_single
seed: 1

material:                          # Table 2
  density: 2790 kg/m^3
  shear_modulus: 0.08 GPa
  poisson_ratio: 0.3
  friction: 0.57
  restitution: 0.5

gravity: [0, 0, 0]

particles:
  from: data/single_sphere.xyzr

boundaries:
  - {name: bottom, type: platen, point: [0, 0, 0], normal: [0, 0, 1], friction: 0.2}
  - {name: top, type: platen, point: [0, 0, 2 mm], normal: [0, 0, -1], friction: 0.2}

breakage:
  criterion:
    type: max_contact_force
    sigma_lim_0: 500 MPa           # Table 2
    d_0: 2 mm
    theta_0: 3 deg                 # with G = 0.08 GPa, 30 deg would need an overlap larger than the radius
    scatter: none                  # the characteristic strength, no Weibull draw
  layout: {type: dfm, orientation: fixed}

protocol:
  - name: crush
    boundaries:
      top: {mode: velocity, velocity: 1 cm/s}
    stop: {time: 0.05 s, breakage_events: 1}
    output: {every: 0.1 ms}
