"""The Zenoh router every lfr service connects to (``python -m services.router``)."""
