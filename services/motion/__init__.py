"""The motion generator (pure core) and the motion service shell."""
