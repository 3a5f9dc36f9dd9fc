"""The position solution every solver produces (RTKLIB status codes) and its outputs:
RTKLIB .pos, NMEA GGA/RMC, CSV, pandas."""

from gnss.solution.model import Dop, Solution

__all__ = ["Dop", "Solution"]
