"""Offline tools and the `lfr` command line: they may import schemas, mcapkit and service cores,
never a service shell; no service imports them."""
