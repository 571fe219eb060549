# yaml-language-server: $schema=./rig.schema.json
# The simulated rig (default). Every parameter of the controller's model of the exoskeleton
# can be overridden under drive: (exotrial/control/params.py gives each default and its
# reasoning); the simulated plant's truth under sim: truth: (exotrial/sim/truth.py).
name: sim
backend: sim
drive:
  I_arm: 0.185
  torque_limit: 20.0
