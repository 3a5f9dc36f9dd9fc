"""Choosing the code measurement of each satellite for single point positioning.

Per satellite one pseudorange: the ionosphere-free combination of the two preferred bands when
both are tracked (and allowed), else the preferred single-frequency signal, with the broadcast
group delay of each signal removed (:func:`gnss.models.orbit.group_delay_m`) so the result matches the
broadcast clock whatever signals the receiver tracked.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np

from gnss.models.ephemeris import Ephemeris, GlonassEphemeris
from gnss.models.orbit import group_delay_m
from gnss.obs import CLIGHT, Epoch, SatObs, carrier_frequency

# Signals by preference for each (system, band role): first = primary, second = IF partner.
SIGNAL_PRIORITY: dict[str, tuple[tuple[str, ...], ...]] = {
    "G": (("1C", "1W", "1P", "1X", "1L", "1S"), ("2W", "2P", "2X", "2L", "2S", "2C", "2D")),
    "J": (("1C", "1X", "1L", "1S"), ("2X", "2L", "2S")),
    "E": (("1C", "1X", "1B"), ("5Q", "5X", "5I", "7Q", "7X", "7I")),
    "C": (("2I", "2X", "2Q"), ("7I", "7X", "7Q", "6I", "6X", "6Q")),
    "R": (("1C", "1P"), ("2C", "2P")),
    "S": (("1C",), ()),
}


@dataclass(frozen=True, slots=True)
class CodeMeasurements:
    """Per-satellite measurements (arrays aligned with ``sats``).

    ``pr`` [m] group-delay corrected; ``freq`` [Hz] of the primary signal (for scaling the
    broadcast ionosphere) ; ``iflc``: True where ``pr`` is ionosphere-free; ``cn0`` [dB-Hz] of
    the primary; ``dop`` [Hz] primary Doppler (NaN if absent) and ``lam`` its wavelength [m];
    ``noise_factor``: factor on the code sigma from the combination (1 single, ~3 L1/L2 IF).
    ``var_factor``: factor on the zenith code variance of the measurement, propagated through
    the combination from each signal's own C/N0 and carrier smoothing (see
    :func:`select_code`); None when not computed (then ``noise_factor ** 2`` and the primary
    C/N0 apply).
    """

    sats: tuple[str, ...]
    codes: tuple[str, ...]
    pr: np.ndarray
    freq: np.ndarray
    iflc: np.ndarray
    cn0: np.ndarray
    dop: np.ndarray
    lam: np.ndarray
    noise_factor: np.ndarray
    var_factor: np.ndarray | None = None


def _first(so: SatObs, codes: Sequence[str]):
    for c in codes:
        s = so.signals.get(c)
        if s is not None and math.isfinite(s.pr) and s.pr > 1e6:
            return s
    return None


def _fcn(so: SatObs, eph: Ephemeris) -> int | None:
    if so.glo_fcn is not None:
        return so.glo_fcn
    return eph.fcn if isinstance(eph, GlonassEphemeris) else None


def signal_variance_factor(cn0: float, cn0_ref_dbhz: float, smooth: float = 1.0) -> float:
    """Factor on the code variance of one signal: 10^((ref - C/N0)/10) below the reference
    C/N0 (code noise variance goes as 1/(C/N0)), 1 above or when C/N0 is unknown; times the
    variance ratio ``smooth`` of carrier smoothing."""
    c = 10.0 ** (max(cn0_ref_dbhz - cn0, 0.0) / 10.0) if math.isfinite(cn0) else 1.0
    return c * smooth


def select_code(epoch: Epoch, sats: Sequence[str], ephs: Sequence[Ephemeris],
                iono: str = "auto", cn0_ref_dbhz: float | None = None,
                smooth_var: Mapping[tuple[str, str], float] | None = None
                ) -> tuple[CodeMeasurements, dict[str, str]]:
    """Measurements for ``sats`` (each with its ephemeris in ``ephs``) of ``epoch``.

    ``iono``: "auto" (ionosphere-free where two bands are tracked, else single), "iflc" (only
    dual-frequency satellites), "klobuchar"/"off" (single frequency only). Returns the
    measurements and a reason for every satellite left out.
    With ``cn0_ref_dbhz`` the result carries ``var_factor``: per signal
    :func:`signal_variance_factor` (its own C/N0, and ``smooth_var[(sat, code)]``, the
    smoothing variance ratio, default 1), through the combination
    (g^2 v1 + v2) / (g - 1)^2 for the ionosphere-free one: a weak second signal (e.g. the
    semi-codeless L2 P(Y), often 10 dB below L1 C/A) weighs on the combination as it should.
    """
    if iono not in ("auto", "iflc", "klobuchar", "off"):
        raise ValueError(f"iono option {iono!r}: expected auto, iflc, klobuchar or off")
    rows = []
    vfs = []
    why: dict[str, str] = {}
    sv = smooth_var or {}
    ref = cn0_ref_dbhz if cn0_ref_dbhz is not None else math.nan

    def vf(sat, s):
        return signal_variance_factor(s.cn0, ref, sv.get((sat, s.code), 1.0))
    for sat, eph in zip(sats, ephs):
        so = epoch.sats[sat]
        prio = SIGNAL_PRIORITY.get(sat[0])
        if prio is None:
            why[sat] = f"system {sat[0]} not supported"
            continue
        fcn = _fcn(so, eph)
        s1 = _first(so, prio[0])
        second = prio[1] if len(prio) > 1 else ()
        if s1 is None and second:
            # No primary band (e.g. BeiDou C02 without B1I): a single-frequency measurement on
            # the second band, whose group delay the broadcast message also gives.
            s1, second = _first(so, second), ()
        if s1 is None:
            why[sat] = "no usable pseudorange on a supported signal"
            continue
        f1 = carrier_frequency(sat, s1.code, fcn)
        d1 = group_delay_m(eph, s1.code)
        if not (math.isfinite(f1) and math.isfinite(d1)):
            why[sat] = f"no frequency/group delay for {s1.code}" + (
                " (GLONASS channel unknown)" if sat[0] == "R" and fcn is None else "")
            continue
        lam1 = CLIGHT / f1
        row = None
        if iono in ("auto", "iflc") and second:
            s2 = _first(so, second)
            if s2 is not None:
                f2 = carrier_frequency(sat, s2.code, fcn)
                d2 = group_delay_m(eph, s2.code)
                if math.isfinite(f2) and math.isfinite(d2):
                    g = (f1 / f2) ** 2
                    pr = (g * (s1.pr - d1) - (s2.pr - d2)) / (g - 1.0)
                    nf = math.sqrt(g * g + 1.0) / (g - 1.0)
                    row = (sat, f"{s1.code}+{s2.code}", pr, f1, True, s1.cn0, s1.dop, lam1, nf)
                    v = (g * g * vf(sat, s1) + vf(sat, s2)) / (g - 1.0) ** 2
        if row is None:
            if iono == "iflc":
                why[sat] = "no second-band pseudorange for the ionosphere-free combination"
                continue
            row = (sat, s1.code, s1.pr - d1, f1, False, s1.cn0, s1.dop, lam1, 1.0)
            v = vf(sat, s1)
        rows.append(row)
        vfs.append(v)
    if not rows:
        empty = np.zeros(0)
        return CodeMeasurements((), (), empty, empty, empty.astype(bool), empty, empty, empty,
                                empty, None if cn0_ref_dbhz is None else empty), why
    cols = list(zip(*rows))
    return CodeMeasurements(tuple(cols[0]), tuple(cols[1]), np.array(cols[2], float),
                            np.array(cols[3], float), np.array(cols[4], bool),
                            np.array(cols[5], float), np.array(cols[6], float),
                            np.array(cols[7], float), np.array(cols[8], float),
                            None if cn0_ref_dbhz is None else np.array(vfs, float)), why
