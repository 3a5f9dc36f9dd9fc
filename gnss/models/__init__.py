"""Broadcast models: ephemerides and their store, satellite orbits and clocks (Keplerian and
GLONASS), ionosphere and troposphere delays, receiver antenna phase centres (ANTEX)."""
