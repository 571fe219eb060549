"""A lab's own sensors, described in the rig file (a DBC, a drive object, a CANopen node, a
serial Xsens MTi) and resolved into one plan that the host decodes and the simulated rig
encodes."""
