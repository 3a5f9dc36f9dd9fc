"""What the RTK model leaves out, said where it matters: the filter does not estimate the
ionosphere (RTKLIB's ``ionoopt=brdc``, not ``est-stec``), so on a long baseline the
differential ionospheric delay goes into the fixed positions -- measured in simulation at
30 km: within 7.7 cm with a 1 % stronger ionosphere at the rover, 10-16 cm off with 3 %
(README, "Baseline length"). And a base position given by the user that the base's own
records contradict."""

from __future__ import annotations

import numpy as np

LONG_BASELINE_KM = 20.0
# a receiver's own position (RINEX APPROX POSITION, an unfinished survey-in) is metres to tens
# of metres off; a given position this far from it is more likely a typo or another station's
GIVEN_BASE_FAR_M = 100.0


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


def given_base_far(given, own, own_source: str, limit_m: float = GIVEN_BASE_FAR_M) -> str:
    """Why a base position the user gave (ECEF [m]) looks wrong: '' unless the base's own
    station position ``own`` (ECEF [m]; ``own_source`` says where it is from, e.g. "RTCM 1005
    of base.rtcm3") is more than ``limit_m`` away. Every RTK solution moves with an error in
    the base position, and beyond a few tens of metres the ambiguities stop fixing."""
    if given is None or own is None:
        return ""
    d = float(np.linalg.norm(np.asarray(given, float) - np.asarray(own, float)))
    if d <= limit_m:
        return ""
    return (f"the given base position is {d / 1000:.3f} km from the {own_source} "
            f"({' '.join(f'{v:.4f}' for v in own)} m): every solution moves with an error in it; "
            "check it is this base antenna's, ECEF in metres")
