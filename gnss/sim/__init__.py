"""Simulated GNSS: a synthetic constellation with broadcast ephemerides and raw observations
of one or more antennas, in the project's own observation model (see :mod:`gnss.obs`)."""
