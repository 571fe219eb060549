# yaml-language-server: $schema=./rig.schema.json
# A CAN IMU described by its DBC (imu-3frame.dbc, beside this file): gyro rate and two linear
# axes from three 8-byte frames at 100 Hz, assembled only when their 4-bit counters agree,
# each signal's status nibble checked. can_sim encodes the simulated IMU from the same DBC, so
# this dry-runs the lab's own description. For the real rig: backend can, your bus, your DBC.
name: can-sim-dbc-imu
backend: can_sim
drive:
  imu_rate_hz: 100          # the DBC's GenMsgCycleTime: 10 ms
imu:
  mode: two_axis_linear     # the IMU's x and y axes in the arm's plane
  radius_m: 0.30
can:
  interface: virtual
  channel: exotrial
  dbc: imu-3frame.dbc
sensors:
  gyro:  {source: can, signal: IMU_TX1.YawRate, counter: MsgCounter, status: YawRate_Stat}
  acc_t: {source: can, signal: IMU_TX2.AX, counter: MsgCounter, status: AX_Stat}
  acc_r: {source: can, signal: IMU_TX1.AY, counter: MsgCounter, status: AY_Stat}
