# The single-fault checklist of issue 23 (docs/safety.md, "Fault campaign"): every fault kind
# of the twin, one at a time, on the knee and the hip-knee CPM over the small, median and
# large patients, at two onsets (the start of the first movement, and the return). Table 2's
# hip motor cannot hold most of these legs: those runs are refused before they start
# (docs/patient.md: only the small patient's knee CPM starts), and reported so.
# Values are SI (rad, rad/s, V, N m, s). Paths are relative to this file's folder.
#   llrr faults config/faults/checklist.yaml -o results/checklist --workers 2
#   llrr faults report results/checklist -o results/checklist/report
robot: [../llrr.yaml]
exercises: [../cpm_knee.yaml, ../cpm_hip_knee.yaml]
patients: [../patient_small.yaml, ../patient_median.yaml, ../patient_large.yaml]
set:
  exercise.repetitions: 1
onsets: [4.5, 11.0]
faults:
  # sensors
  - {kind: encoder_frozen, joint: knee}
  - {kind: encoder_offset, joint: knee, offset: 0.1}            # 5.7 deg jump
  - {kind: encoder_noise, joint: knee, sigma: 0.02, duration: 0.5, seed: 1}
  - {kind: states_lost}
  - {kind: sensor_nan, joint: knee}
  - {kind: current_zero, joint: hip}
  # actuator and power
  - {kind: open_circuit, joint: hip}
  - {kind: driver_stuck, joint: knee, voltage: 12.0}
  - {kind: supply_sag, voltage: 6.0}
  - {kind: power_loss}                                          # Table 2: no brake
  - {kind: power_loss, brake: [40.0, 20.0, 5.0]}                # with holding brakes
  # mechanics
  - {kind: friction_jump, joint: knee, torque: 5.0}
  - {kind: obstruction, joint: knee, angle: -0.45, stiffness: 2000.0, side: 1}
  # communication
  - {kind: command_delay, joint: all, delay: 0.05}
  - {kind: command_drop, joint: all, probability: 0.5, seed: 1}
  # patient
  - {kind: spastic_catch, joint: knee, threshold: 0.2, gain: 30.0}
  - {kind: clonus, joint: knee, amplitude: 8.0, frequency: 6.0}
  - {kind: sustained_resistance, joint: knee, torque: 15.0}
  - {kind: voluntary_push, joint: knee, torque: 20.0, duration: 1.0}
sampling: {method: grid}
chunk_size: 6
bars: {soft_range: 2 deg, over_cap: 0.1, drop: 5 deg, detection: 0.1}
