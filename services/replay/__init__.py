"""Replay: republish a recording's payloads on their keys with the recorded timing."""
