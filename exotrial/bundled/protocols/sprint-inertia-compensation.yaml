# yaml-language-server: $schema=./protocol.schema.json
# The paper's protocol (Aguirre-Ollinger et al., §2.3.1 and §2.3.5):
# UNCOUPLED x5, BASELINE x5, a calibration ramp of I_c, ASSIST x11 with catch trials #4, #8, #11.
name: sprint-inertia-compensation
version: "1.0"
description: >
  Two-cursor sprint task. Target speed 20 % above the preferred RMS swing velocity.
  First trial of each condition block is an adaptation trial, dropped from analysis.
task:
  trial_duration_s: 15.0
  target_speed_factor: 1.2
  rms_window_s: 1.0
  countdown_s: 3.0
  rest_s: 20.0
preferred_velocity:
  duration_s: 20.0
  discard_initial_s: 5.0
  statistic: mean
blocks:
  - kind: uncoupled
    trials: 5
    drop_first: true
  - kind: baseline
    trials: 5
    drop_first: true
  - kind: calibration
    I_c_start_kgm2: -0.02
    I_c_step_kgm2: -0.01
    dwell_s: 5.0
    I_c_limit_kgm2: -0.20
    trial_duration_s: 15.0
  - kind: assist
    trials: 11
    drop_first: true
    I_c: calibrated
    catch:
      - {type: ic_off_window, trial: 4, t_on_s: 15.0, t_off_s: 22.5, duration_s: 30.0}
      - {type: ic_off_window, trial: 8, t_on_s: 15.0, t_off_s: 22.5, duration_s: 30.0}
      - {type: ic_off, trial: 11}
controller:
  I_e_d_kgm2: 0.035
  cutoff_hz: 4.0
  filter_order: 4
  torque_limit_Nm: 20.0
  angle_min_rad: -1.0
  angle_max_rad: 1.4
  velocity_limit_rad_s: 12.0
  I_c_limit_kgm2: -0.20
