# Polydisperse spheres (1-3 mm) rain into a rigid cylinder (20 mm diameter)
# on a rigid bottom platen and settle: the paper's Table 2 material.
# Run: frmdem run examples/deposition.yaml   (about a minute on 2 cores)
# The settled packing (runs/deposition/packing.csv) is what later runs start from.
name: deposition
seed: 42

material:
  density: 2790 kg/m^3
  shear_modulus: 0.08 GPa
  poisson_ratio: 0.3
  friction: 0.57
  restitution: 0.5

gravity: [0, 0, -9.81 m/s^2]

particles:
  generate:
    count: 3000
    grading:                       # percent passing by mass at each sieve size
      sizes:   [1 mm, 1.5 mm, 2 mm, 2.5 mm, 3 mm]
      passing: [0 %, 20 %, 45 %, 75 %, 100 %]
    region:                        # placed at random, without overlap, well above the floor
      shape: cylinder
      center: [0, 0, 0]
      radius: 9.5 mm
      z_min: 2 mm
      z_max: 300 mm

boundaries:
  - name: bottom
    type: platen
    point: [0, 0, 0]
    normal: [0, 0, 1]
    friction: 0.2
    area_from: wall
  - name: wall
    type: cylinder
    radius: 10 mm
    friction: 0.2
    height: 60 mm

protocol:
  - name: settle
    stop:
      time: 1.2 s
      settled:                     # ends early once quiet
        kinetic_energy: 1e-10 J    # per particle
        unbalanced_force: 0.02
        after: 0.3 s
    output:
      every: 2 ms
      vtk_every: 20 ms

output:
  vtk: true
