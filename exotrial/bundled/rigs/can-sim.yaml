# yaml-language-server: $schema=./rig.schema.json
# Dry run of the CAN path: the CAN rig code against a simulated CiA 402 drive (and simulated
# subject) joined to it by an in-process link (exotrial/sim/can_link.py). No hardware needed.
# The simulated drive is built from `can.eds` when given (a lab's own drive's EDS, relative to
# this file), else from the project's own EDS. The limits are a real rig's strict defaults.
name: can-sim
backend: can_sim
can:
  interface: virtual
  channel: exotrial
