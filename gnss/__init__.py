"""GNSS input, orbits and positioning.

Flow: bytes -> frames (:mod:`gnss.io.framing`) -> messages -> observations / ephemerides
(:mod:`gnss.obs`, :mod:`gnss.models.ephemeris`) -> solvers -> solutions. This package never imports
``control``, ``estimation`` or ``tools``.
"""
