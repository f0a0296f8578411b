# A small virtual trial (docs/trials.md): the knee CPM of config/cpm_knee.yaml, one repetition,
# over adults of both sexes with knee-extensor spasticity, on robots whose knee friction
# varies from unit to unit, with the controller's model feedforward on or off. Table 2's hip
# motor cannot hold most adult legs in this posture (docs/patient.md): expect most runs
# refused, the light and short patients to run, and those without feedforward to track the
# knee worse than the 1 deg bar (the worst runs). A Saltelli design gives Sobol indices of
# the indicators (pass, refused); the errors, defined only where the exercise started, get
# RBD-FAST estimates over those runs. 2048 runs (N = 256, D = 6: N (D + 2)):
#   llrr trial config/trials/example.yaml -o results/example
#   llrr trial report results/example -o results/example/report
# Paths in fixed.params are relative to this file's folder.
fixed:
  params: [../llrr.yaml, ../cpm_knee.yaml, ../patient_median.yaml]
  set:                              # flat names, as llrr-exercise --set
    exercise.repetitions: 1
varied:                             # flat names; a list is a choice of equally likely values
  patient.sex: [female, male]
  patient.height: {distribution: normal, mean: 1.70, sd: 0.09, low: 1.50, high: 1.95}   # m
  patient.body_mass: {distribution: lognormal, median: 75.0, sigma: 0.18, low: 45.0, high: 130.0}  # kg
  patient.spasticity.knee_extensors: [0, 1, 1.5, 2, 3]   # MAS grades
  knee.coulomb_friction: {distribution: uniform, low: 0.6, high: 0.9}   # N m
  controller.feedforward: [model, none]                  # the design question
sampling:
  method: saltelli                  # grid (with levels: N) | lhs | sobol | saltelli
  runs: 256                         # N, a power of 2
  seed: 1
chunk_size: 64                      # runs per task and per Parquet file
report:                             # checked with the rest, read by llrr trial report
  rms_bar: {hip: 1 deg, knee: 1 deg, ankle: 2 deg}   # a pass tracks each joint within this rms error
                                    # (the ankle holds 1.5 deg off in a friction dead band: docs/trials.md)
