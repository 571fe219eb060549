# yaml-language-server: $schema=./rig.schema.json
# Dry run of the CAN path with a drive whose EDS has no 0x6007 (abort connection option) and no
# 0x605A, as ZeroErr's eDriver: on a lost host it faults by its own fault reaction, which the
# rig configures (0x605E, 0x1029:01, the 0x1016 heartbeat consumer) and `exotrial-rig check`
# measures live. Sessions on it need that check's record: run
#   exotrial-rig check --rig can-sim-fault-reaction --out DIR
# then copy this file and add `commissioned: <the record it wrote>` under `can:`.
name: can-sim-fault-reaction
backend: can_sim
can:
  interface: virtual
  channel: exotrial
  eds: ../eds/exotrial-sim-drive-fault-reaction.eds
  fault_reaction_option: 0     # 0x605E: 0 the motor free at once (the leg left free), 2 ramp
  comm_error_behaviour: 0      # 0x1029:01: 0 pre-operational, 2 stopped
