"""exotrial.sim: the simulated world (plant, leg, subject, sensors, simulated drive)."""
