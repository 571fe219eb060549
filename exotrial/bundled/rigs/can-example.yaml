# yaml-language-server: $schema=./rig.schema.json
# An example of the real rig over CAN (SocketCAN on can0). Check every value against the
# drive's and the sensors' manuals before use; see exotrial/device/can_rig.py.
name: knee-exo-lab1
backend: can
drive:
  I_arm: 0.185
  torque_limit: 20.0
can:
  interface: socketcan
  channel: can0
  bitrate: 1000000
  node_id: 1
  host_id: 100
  rated_torque_Nm: 20.0
  counts_per_rev: 131072
  drive_heartbeat_ms: 100
  host_heartbeat_timeout_ms: 50
  abort_connection_option: 3
  torque_frame_id: 0x300
  imu_frame_id: 0x310
