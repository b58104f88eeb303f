"""Recordings: writing, reading in log-time order, checking and recovering MCAP files, restamping.

A core: it imports schemas and the mcap library, never a service, the shell kit or zenoh."""
