# yaml-language-server: $schema=./rig.schema.json
# The torque from a measuring amplifier that is a CANopen node itself (CiA 404): its TPDO1 is
# configured to carry the process value on every SYNC and its heartbeat is watched as the
# drive's. can_sim simulates the node from the same EDS.
name: can-sim-canopen-amplifier
backend: can_sim
can:
  interface: virtual
  channel: exotrial
sensors:
  torque:
    source: canopen
    node_id: 5
    eds: ../eds/exotrial-sim-amplifier.eds
    object: "0x7130:01"     # AI input PV, INTEGER16
    scale: 0.002            # N·m per count, as the amplifier is set
