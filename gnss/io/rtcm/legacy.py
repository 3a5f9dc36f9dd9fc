"""Legacy RTCM3 observation messages 1001-1004 (GPS) and 1009-1012 (GLONASS), station
messages 1005/1006/1007/1008/1033 and 1013 system parameters, from pyrtcm-parsed messages.

pyrtcm has already applied the DF scale factors (metres, dB-Hz); here we only rebuild the
observables and map codes to RINEX 3.
"""

from __future__ import annotations

import math

from gnss.io.events import StationInfo
from gnss.obs import CLIGHT, SignalObs

PR_UNIT_GPS = 299792.458  # DF014 ambiguity unit [m] (1 light-millisecond)
PR_UNIT_GLO = 599584.916  # DF044 ambiguity unit [m] (2 light-milliseconds)

_GPS_L2 = {0: "2X", 1: "2P", 2: "2D", 3: "2W"}
# DF012/DF018/DF042/DF048 and DF017/DF047 invalid sentinels after pyrtcm scaling
_PHASE_INVALID = -262.144
_DIFF_INVALID = -163.84


def legacy_lock_s(ind: int) -> float:
    """DF013/DF019/DF043/DF049 lock time indicator (7 bits) -> minimum lock time [s]."""
    if ind < 24:
        return float(ind)
    if ind < 48:
        return 2.0 * ind - 24
    if ind < 72:
        return 4.0 * ind - 120
    if ind < 96:
        return 8.0 * ind - 408
    if ind < 120:
        return 16.0 * ind - 1176
    if ind < 127:
        return 32.0 * ind - 3096
    return 937.0


def legacy_observations(msg, wavelength) -> list[tuple[str, int | None, SignalObs, float]]:
    """Observations of a 1001-1004 or 1009-1012 message.

    ``wavelength(sat, code, fcn)`` gives the carrier wavelength [m] (NaN if unknown).
    Returns (sat, glo_fcn, SignalObs with lock_s set, lock_s) tuples; the caller applies the
    slip logic and epoch time.
    """
    ident = int(msg.identity)
    glo = ident >= 1009
    n = int(getattr(msg, "DF035" if glo else "DF006"))
    out = []
    for k in range(1, n + 1):
        sfx = f"_{k:02d}"
        g = lambda df: getattr(msg, df + sfx, None)  # noqa: E731
        if glo:
            prn = int(g("DF038"))
            fcn = int(g("DF040")) - 7 if g("DF040") is not None else None
            if not 1 <= prn <= 24:
                continue
            sat, unit = f"R{prn:02d}", PR_UNIT_GLO
            f1 = ("1P" if g("DF039") else "1C")
            f2 = ("2P" if g("DF046") else "2C")
            fields = ("DF041", "DF042", "DF043", "DF044", "DF045", "DF047", "DF048", "DF049", "DF050")
        else:
            prn = int(g("DF009"))
            fcn = None
            if 1 <= prn <= 32:
                sat = f"G{prn:02d}"
            elif 40 <= prn <= 58:
                sat = f"S{prn + 80 - 100:02d}"
            else:
                continue
            unit = PR_UNIT_GPS
            f1 = "1P" if g("DF010") else "1C"
            f2 = _GPS_L2.get(int(g("DF016") or 0), "2X")
            fields = ("DF011", "DF012", "DF013", "DF014", "DF015", "DF017", "DF018", "DF019", "DF020")
        pr_f, cp_f, lk_f, amb_f, cn_f, d2_f, cp2_f, lk2_f, cn2_f = fields
        pr1_mod = g(pr_f)
        amb = g(amb_f)
        if pr1_mod is None:
            continue
        pr1 = pr1_mod + (amb or 0) * unit
        # 1001/1003/1009/1011 have no ambiguity field: the range is only known modulo `unit`.
        has_amb = amb is not None
        sigs = [(f1, pr1, g(cp_f), g(lk_f), g(cn_f))]
        d2 = g(d2_f)
        if d2 is not None or g(cp2_f) is not None:
            pr2 = math.nan if d2 is None or abs(d2 - _DIFF_INVALID) < 1e-9 else pr1 + d2
            sigs.append((f2, pr2, g(cp2_f), g(lk2_f), g(cn2_f)))
        for code, pr, cpd, lk, cn in sigs:
            lam = wavelength(sat, code, fcn)
            cp = math.nan
            if cpd is not None and abs(cpd - _PHASE_INVALID) > 1e-9 and lam == lam:
                cp = (pr1 + cpd) / lam
            lock_s = legacy_lock_s(int(lk)) if lk is not None else math.nan
            s = SignalObs(code, pr=pr if has_amb else math.nan, cp=cp if has_amb else math.nan,
                          cn0=float(cn) if cn else math.nan, lock_s=lock_s)
            out.append((sat, fcn, s, lock_s))
    return out


def station_info(msg) -> StationInfo:
    """1005/1006 ARP, 1007/1008 antenna descriptor, 1033 receiver and antenna descriptor."""
    ident = int(msg.identity)
    sid = int(getattr(msg, "DF003", 0))
    if ident in (1005, 1006):
        ecef = (float(msg.DF025), float(msg.DF026), float(msg.DF027))
        h = float(getattr(msg, "DF028", 0.0) or 0.0)
        return StationInfo(sid, ecef, h, source=f"RTCM {ident}")
    ant = _chars(msg, "DF030", "DF029")
    rcv = _chars(msg, "DF228", "DF227") if ident == 1033 else ""
    return StationInfo(sid, None, 0.0, antenna=ant, receiver=rcv, source=f"RTCM {ident}")


def _chars(msg, df: str, count_df: str) -> str:
    n = int(getattr(msg, count_df, 0) or 0)
    return "".join(str(getattr(msg, f"{df}_{i:02d}", "")) for i in range(1, n + 1)).strip()


def gpst_from_mjd(mjd: int, utc_sod: int, leap: int) -> float:
    """1013 fields (MJD, UTC seconds of day, GPS-UTC leap seconds) -> GPST seconds since the
    GPS epoch (1980-01-06 = MJD 44244)."""
    return (mjd - 44244) * 86400.0 + utc_sod + leap


def wavelength_of(freq_hz: float) -> float:
    return CLIGHT / freq_hz if freq_hz == freq_hz and freq_hz > 0 else math.nan
