# The simulated rig (default). Every drive parameter can be overridden here; see
# exotrial/device/params.py for each default and the reasoning behind it.
name: sim
backend: sim
drive:
  I_arm: 0.185
  torque_limit: 20.0
