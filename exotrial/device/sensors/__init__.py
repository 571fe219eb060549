"""The host's side of the sensors (exotrial.bus.sensors describes them): hub, the loop's
decoded values and their freshness, and the serial feed."""
