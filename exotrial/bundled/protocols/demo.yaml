# yaml-language-server: $schema=./protocol.schema.json
# A short dry run (about one minute of trials): one trial of each kind, a fast calibration ramp
# and one ASSIST catch trial of each type. Not for data collection.
name: demo
version: "1.0"
description: Dry run of every step of the paper's protocol in about a minute.
task:
  trial_duration_s: 8.0
  countdown_s: 1.0
  rest_s: 1.0
preferred_velocity:
  duration_s: 8.0
  discard_initial_s: 3.0
blocks:
  - kind: uncoupled
    trials: 1
    drop_first: false
  - kind: baseline
    trials: 1
    drop_first: false
  - kind: calibration
    I_c_start_kgm2: -0.06
    I_c_step_kgm2: -0.03
    dwell_s: 2.0
    I_c_limit_kgm2: -0.18
    trial_duration_s: 10.0
  - kind: assist
    trials: 3
    drop_first: false
    catch:
      - {type: ic_off_window, trial: 2, t_on_s: 5.0, t_off_s: 8.0, duration_s: 10.0}
      - {type: ic_off, trial: 3}
