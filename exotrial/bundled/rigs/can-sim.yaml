# Dry run of the CAN path: the CAN rig code against a simulated CiA 402 drive (and simulated
# subject) on an in-process virtual bus. No hardware needed.
name: can-sim
backend: can_sim
can:
  interface: virtual
  channel: exotrial
  reply_timeout_ms: 20.0
