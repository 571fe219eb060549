"""Commissioning a rig before its first subject: `exotrial-rig check` (sensors present, fresh,
at rest, wired with the right sign and scale) and `exotrial-rig identify` (the free arm's
I_arm, b_arm, k_arm and friction, into a new rig file)."""
