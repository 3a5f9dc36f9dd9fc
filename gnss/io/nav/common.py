"""Small pieces shared by the per-system navigation decoders: accuracy tables, counters."""

from __future__ import annotations

import math

# GPS/QZSS/BeiDou URA index -> accuracy [m] (IS-GPS-200 20.3.3.3.1.3; index 15 = no prediction).
URA_M = (2.4, 3.4, 4.85, 6.85, 9.65, 13.65, 24.0, 48.0, 96.0, 192.0, 384.0, 768.0, 1536.0,
         3072.0, 6144.0, math.nan)


def ura_m(index: int) -> float:
    return URA_M[index] if 0 <= index < len(URA_M) else math.nan


def galileo_sisa_m(index: int) -> float:
    """Galileo SISA index -> accuracy [m] (Galileo OS SIS ICD 5.1.12; 255 = NAPA -> NaN)."""
    if index < 50:
        return index * 0.01
    if index < 75:
        return 0.5 + (index - 50) * 0.02
    if index < 100:
        return 1.0 + (index - 75) * 0.04
    if index < 126:
        return 2.0 + (index - 100) * 0.16
    return math.nan


def bump(stats: dict[str, int], key: str, n: int = 1) -> None:
    stats[key] = stats.get(key, 0) + n
