"""viz: the bus live in Foxglove (WebSocket server; scene, transform and behavior-map cores)."""
