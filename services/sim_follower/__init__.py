"""The simulated follower robot: world, body, firmware logic (pure) and its TCP service."""
