"""The simulated Leptrino force sensor: the device model (pure) and its TCP service."""
