# yaml-language-server: $schema=./rig.schema.json
# An Xsens MTi on a serial port (Xbus MTData2: rate of turn, acceleration), as the paper's rig
# read its MT9: the gyro about the knee axis (z) and two linear axes in the arm's plane.
# can_sim puts a simulated MTi on a pseudo-terminal in place of the port and the host reads it
# with pyserial. For the real rig: backend can and the MTi's port.
name: can-sim-serial-mti
backend: can_sim
imu:
  mode: two_axis_linear
  radius_m: 0.30
can:
  interface: virtual
  channel: exotrial
sensors:
  gyro:  {source: serial, port: /dev/ttyUSB0, baudrate: 921600, data: rate_of_turn, axis: z}
  acc_t: {source: serial, port: /dev/ttyUSB0, baudrate: 921600, data: acceleration, axis: x}
  acc_r: {source: serial, port: /dev/ttyUSB0, baudrate: 921600, data: acceleration, axis: y}
