# Dry run of the CAN path: the CAN rig code against a simulated CiA 402 drive (and simulated
# subject) on an in-process virtual bus. No hardware needed.
name: can-sim
backend: can_sim
can:
  interface: virtual
  channel: exotrial
  reply_timeout_ms: 20.0
  # The simulated drive is a Python thread in the worker process: on a small (2-core) machine
  # the OS sometimes runs it 5-10 ms late, which a real drive never is. These limits let a
  # dry run ride that out; a real rig keeps the strict defaults (5 ticks, 3 control periods,
  # 2.5 IMU periods).
  lost_tpdo_limit: 20
sensors:
  torque_max_age_periods: 10
  imu_max_age_periods: 6
