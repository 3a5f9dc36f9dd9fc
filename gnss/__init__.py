"""GNSS input, orbits and positioning.

Flow: bytes -> frames (:mod:`gnss.framing`) -> messages -> observations / ephemerides
(:mod:`gnss.obs`, :mod:`gnss.ephemeris`) -> solvers -> solutions. This package never imports
``control``, ``estimation`` or ``tools``.
"""
