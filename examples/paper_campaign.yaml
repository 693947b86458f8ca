# The paper's matrix: five confining pressures x {no breakage, DFM,
# expansion} on the paper-scale specimen of triaxial_expansion.yaml (Table 2),
# 15 runs, each to 30 % axial strain; `frmdem campaign` runs them a few at a
# time, skips the ones already completed, and writes
# runs/paper_campaign/comparison/ (Tables 3-4 analogues, critical-state lines).
# theta_0 is set per pressure so that the expansion runs break Table 4's
# share of the originals (docs/validation.md, "Calibrating theta_0"); DFM runs
# with the same values. Long: hours per breakage run at 1-2 MPa on one core
# (2.4 and 4.9 h at 2 MPa), and the 2 MPa runs pass the default
# breakage.max_particles (50 x the initial count: up to 501 289 particles).
# Run: frmdem campaign examples/paper_campaign.yaml --max-particles 600000
name: paper_campaign
run: triaxial_expansion.yaml
pressures: [50 kPa, 100 kPa, 500 kPa, 1 MPa, 2 MPa]
layouts: [none, dfm, expansion]
threads: 1
per_pressure:
  # from the 50 and 100 kPa sweeps and the theta_0 = 7 deg runs; 500 kPa
  # from 5.4 deg (351 originals broken) and 5.2 deg (445; Table 4: 539),
  # count ~ (sin^2 theta_0)^-3.2 there; 1 MPa from 6.2 deg (628) and
  # 5.8 deg (866; Table 4: 1201), count ~ (sin^2 theta_0)^-2.4 there; 5.4 deg
  # broke 829 originals by 20.8 % strain, then its fragments passed the
  # cascade guard (146 432 particles), so 1 MPa stays at 5.8 deg; 2 MPa a
  # guess, whose expansion run broke 1 558 originals (Table 4: 1 501)
  breakage.criterion.theta_0: [2.6 deg, 3.3 deg, 5.0 deg, 5.8 deg, 5.9 deg]
