# The paper's matrix: five confining pressures x {no breakage, DFM,
# expansion} on the paper-scale specimen of triaxial_expansion.yaml (Table 2,
# theta_0 = 7 deg), 15 runs, each to 30 % axial strain; `frmdem campaign`
# runs them a few at a time, skips the ones already completed, and writes
# runs/paper_campaign/comparison/ (Tables 3-4 analogues, critical-state lines).
# Long: the breakage runs take about half an hour each on one core at 1 MPa.
# Run: frmdem campaign examples/paper_campaign.yaml
name: paper_campaign
run: triaxial_expansion.yaml
pressures: [50 kPa, 100 kPa, 500 kPa, 1 MPa, 2 MPa]
layouts: [none, dfm, expansion]
threads: 1
