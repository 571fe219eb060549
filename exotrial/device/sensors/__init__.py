"""A lab's own sensors, described in the rig file (a DBC, a drive object, a CANopen node, a
serial Xsens MTi) and decoded by the ecosystem's tools: spec (the rig file's forms), plan (one
resolved description, used by the host and the simulated rig alike), hub (the loop's decoded
values and their freshness)."""
