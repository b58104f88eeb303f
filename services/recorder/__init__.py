"""Recorder: Zenoh traffic under ``lfr/<robot>/**`` into MCAP files (sink core, check, CLI)."""
