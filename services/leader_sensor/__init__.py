"""Leader force sensor: Leptrino 6-axis F/T codec, host-side processing and driver."""
