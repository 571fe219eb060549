# yaml-language-server: $schema=./rig.schema.json
# The torque amplifier's ±10 V output wired into the drive's analog input 1 and read as a
# drive object in TPDO2 on every SYNC (maxon's EPOS4: 0x3160:01, "Analog input 1 voltage",
# INTEGER16, mV). scale: N·m per mV (an amplifier set to 50 N·m at 10 V: 0.005).
name: can-sim-drive-analog
backend: can_sim
can:
  interface: virtual
  channel: exotrial
sensors:
  torque: {source: drive, object: "0x3160:01", scale: 0.005, offset: 0.0}
