"""What the RTK model leaves out, said where it matters: the filter does not estimate the
ionosphere (RTKLIB's ``ionoopt=brdc``, not ``est-stec``), so on a long baseline the
differential ionospheric delay goes into the fixed positions -- measured in simulation at
30 km: within 7.7 cm with a 1 % stronger ionosphere at the rover, 10-16 cm off with 3 %
(README, "Baseline length")."""

from __future__ import annotations

import numpy as np

LONG_BASELINE_KM = 20.0


def long_baseline_note(positions, ref, limit_km: float = LONG_BASELINE_KM) -> str:
    """One line when the median distance of ``positions`` ((n, 3) ECEF [m], RTK solutions)
    from the base ``ref`` (ECEF [m]; None in moving-base mode) exceeds ``limit_km``; else ''."""
    if ref is None:
        return ""
    pos = np.asarray(positions, float).reshape(-1, 3)
    if not len(pos):
        return ""
    km = float(np.median(np.linalg.norm(pos - np.asarray(ref, float), axis=1))) / 1000.0
    if km <= limit_km:
        return ""
    return (f"baseline  : {km:.1f} km from the base: no ionosphere estimation, so beyond "
            f"{limit_km:.0f} km fixed solutions carry the differential ionospheric delay "
            "(decimetres on a disturbed day); use a closer base for centimetres")
