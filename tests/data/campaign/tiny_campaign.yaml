# The test suite's quick campaign: two pressures x {none, dfm} on a tiny specimen.
name: tiny
run: tiny_run.yaml
pressures: [100 kPa, 200 kPa]
layouts: [none, dfm]
threads: 1
