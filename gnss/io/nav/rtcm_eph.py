"""RTCM 10403.3 ephemeris messages -> :mod:`gnss.models.ephemeris` objects.

1019 GPS, 1020 GLONASS, 1042 BeiDou, 1044 QZSS, 1045 Galileo F/NAV, 1046 Galileo I/NAV, from a
message parsed by ``pyrtcm.RTCMReader.parse``.

pyrtcm 1.2.1 multiplies most DFs by its own resolution (leaving semicircles as semicircles, and
some fields such as GLONASS gamma_n/tau_n unscaled). So that a wrong or changed resolution in
pyrtcm cannot silently corrupt an orbit, every field is taken back to its integer with pyrtcm's
own table and scaled here from the RTCM standard; a non-integer result raises ValueError.
"""

from __future__ import annotations

from pyrtcm.rtcmtypes_core import RTCM_DATA_FIELDS

from gnss.io.nav.bits import SC2RAD
from gnss.io.nav.common import galileo_sisa_m, ura_m
from gnss.io.nav.glonass_strings import glonass_toe
from gnss.models.ephemeris import GlonassEphemeris, KeplerEphemeris
from gnss.time import (BDT_GPST_OFFSET_S, BDT_WEEK_OFFSET, GAL_WEEK_OFFSET, SECONDS_IN_WEEK,
                       GPSTime, glonass_tod_to_gpst, resolve_tow, resolve_week)

EPHEMERIS_MESSAGES = frozenset({1019, 1020, 1042, 1044, 1045, 1046})
_P2 = [2.0 ** -k for k in range(70)]

# Kepler field -> DF per message, with the standard's scale factor; "sc" marks semicircles.
_GPS = {  # 1019 (IS-GPS-200 scales)
    "iode": ("DF071", 1), "iodc": ("DF085", 1), "toc": ("DF081", 16.0), "toe": ("DF093", 16.0),
    "af2": ("DF082", _P2[55]), "af1": ("DF083", _P2[43]), "af0": ("DF084", _P2[31]),
    "crs": ("DF086", _P2[5]), "delta_n": ("DF087", _P2[43], "sc"), "m0": ("DF088", _P2[31], "sc"),
    "cuc": ("DF089", _P2[29]), "e": ("DF090", _P2[33]), "cus": ("DF091", _P2[29]),
    "sqrt_a": ("DF092", _P2[19]), "cic": ("DF094", _P2[29]),
    "omega0": ("DF095", _P2[31], "sc"), "cis": ("DF096", _P2[29]), "i0": ("DF097", _P2[31], "sc"),
    "crc": ("DF098", _P2[5]), "omega": ("DF099", _P2[31], "sc"),
    "omega_dot": ("DF100", _P2[43], "sc"), "idot": ("DF079", _P2[43], "sc"),
    "tgd": ("DF101", _P2[31]), "health": ("DF102", 1), "week": ("DF076", 1), "ura": ("DF077", 1),
    "fit": ("DF137", 1), "prn": ("DF009", 1),
}
_QZS = {  # 1044
    "prn": ("DF429", 1), "toc": ("DF430", 16.0), "af2": ("DF431", _P2[55]),
    "af1": ("DF432", _P2[43]), "af0": ("DF433", _P2[31]), "iode": ("DF434", 1),
    "crs": ("DF435", _P2[5]), "delta_n": ("DF436", _P2[43], "sc"), "m0": ("DF437", _P2[31], "sc"),
    "cuc": ("DF438", _P2[29]), "e": ("DF439", _P2[33]), "cus": ("DF440", _P2[29]),
    "sqrt_a": ("DF441", _P2[19]), "toe": ("DF442", 16.0), "cic": ("DF443", _P2[29]),
    "omega0": ("DF444", _P2[31], "sc"), "cis": ("DF445", _P2[29]), "i0": ("DF446", _P2[31], "sc"),
    "crc": ("DF447", _P2[5]), "omega": ("DF448", _P2[31], "sc"),
    "omega_dot": ("DF449", _P2[43], "sc"), "idot": ("DF450", _P2[43], "sc"),
    "week": ("DF452", 1), "ura": ("DF453", 1), "health": ("DF454", 1), "tgd": ("DF455", _P2[31]),
    "iodc": ("DF456", 1), "fit": ("DF457", 1),
}
_BDS = {  # 1042 (BDS-SIS-ICD scales)
    "prn": ("DF488", 1), "week": ("DF489", 1), "ura": ("DF490", 1),
    "idot": ("DF491", _P2[43], "sc"), "iode": ("DF492", 1), "toc": ("DF493", 8.0),
    "af2": ("DF494", _P2[66]), "af1": ("DF495", _P2[50]), "af0": ("DF496", _P2[33]),
    "iodc": ("DF497", 1), "crs": ("DF498", _P2[6]), "delta_n": ("DF499", _P2[43], "sc"),
    "m0": ("DF500", _P2[31], "sc"), "cuc": ("DF501", _P2[31]), "e": ("DF502", _P2[33]),
    "cus": ("DF503", _P2[31]), "sqrt_a": ("DF504", _P2[19]), "toe": ("DF505", 8.0),
    "cic": ("DF506", _P2[31]), "omega0": ("DF507", _P2[31], "sc"), "cis": ("DF508", _P2[31]),
    "i0": ("DF509", _P2[31], "sc"), "crc": ("DF510", _P2[6]), "omega": ("DF511", _P2[31], "sc"),
    "omega_dot": ("DF512", _P2[43], "sc"), "tgd": ("DF513", 1e-10), "tgd2": ("DF514", 1e-10),
    "health": ("DF515", 1),
}
_GAL = {  # 1045 and 1046 share all but the signal-specific fields
    "prn": ("DF252", 1), "week": ("DF289", 1), "iode": ("DF290", 1),
    "idot": ("DF292", _P2[43], "sc"), "toc": ("DF293", 60.0), "af2": ("DF294", _P2[59]),
    "af1": ("DF295", _P2[46]), "af0": ("DF296", _P2[34]), "crs": ("DF297", _P2[5]),
    "delta_n": ("DF298", _P2[43], "sc"), "m0": ("DF299", _P2[31], "sc"),
    "cuc": ("DF300", _P2[29]), "e": ("DF301", _P2[33]), "cus": ("DF302", _P2[29]),
    "sqrt_a": ("DF303", _P2[19]), "toe": ("DF304", 60.0), "cic": ("DF305", _P2[29]),
    "omega0": ("DF306", _P2[31], "sc"), "cis": ("DF307", _P2[29]), "i0": ("DF308", _P2[31], "sc"),
    "crc": ("DF309", _P2[5]), "omega": ("DF310", _P2[31], "sc"),
    "omega_dot": ("DF311", _P2[43], "sc"), "tgd": ("DF312", _P2[32]),
}
_GAL_F = {**_GAL, "sisa": ("DF291", 1), "hs_e5a": ("DF314", 1), "dvs_e5a": ("DF315", 1)}
_GAL_I = {**_GAL, "sisa": ("DF286", 1), "tgd2": ("DF313", _P2[32]), "hs_e5b": ("DF316", 1),
          "dvs_e5b": ("DF317", 1), "hs_e1b": ("DF287", 1), "dvs_e1b": ("DF288", 1)}


def _int_field(msg, df: str, where: str) -> int:
    """The transmitted integer of ``df``, undoing pyrtcm's scaling with pyrtcm's own table."""
    try:
        val = getattr(msg, df)
    except AttributeError:
        raise ValueError(f"{where}: field {df} missing from the parsed message") from None
    res = RTCM_DATA_FIELDS[df][2]
    x = val / res if res not in (0, 1) else val
    n = round(x)
    if abs(x - n) > 1e-6 * max(1.0, abs(x)):
        raise ValueError(f"{where}: field {df} = {val!r} is not a multiple of pyrtcm's "
                         f"resolution {res}")
    return int(n)


def _fields(msg, spec: dict, where: str) -> dict[str, float]:
    out = {}
    for name, (df, scale, *unit) in spec.items():
        v = _int_field(msg, df, where)
        out[name] = v * scale * (SC2RAD if unit else 1.0) if scale != 1 else v
    return out


def _check(cond: bool, where: str, field: str, value) -> None:
    if not cond:
        raise ValueError(f"{where}: {field} = {value!r} out of range")


def _toe_time(week: int, toe_s: float, near: GPSTime | None) -> GPSTime:
    """toe from its broadcast week and seconds; with ``near`` close to the data, the one-week
    slip at a week edge (week of transmission vs week of toe) is corrected."""
    t = GPSTime(week, toe_s)
    if near is not None and abs(t - near) > SECONDS_IN_WEEK / 2:
        for alt in (t - SECONDS_IN_WEEK, t + SECONDS_IN_WEEK):
            if abs(alt - near) < SECONDS_IN_WEEK / 2:
                return alt
    return t


def ephemeris_from_rtcm(msg, near: GPSTime | None) -> KeplerEphemeris | GlonassEphemeris | None:
    """Ephemeris of an RTCM 1019/1020/1042/1044/1045/1046 message; None for other messages.

    ``near`` (GPST, e.g. the stream clock or a date hint) resolves the truncated week numbers
    (10-bit GPS/QZSS, 12-bit Galileo, 13-bit BeiDou) and, when the message carries no day
    number, the GLONASS day. Raises ValueError naming the message and field for out-of-range
    content (satellite number, toe/toc beyond a week, sqrt(A) or e of no real orbit, GLONASS
    tb/tk outside the day, or a GLONASS message that cannot be dated).
    """
    try:
        num = int(msg.identity)
    except (AttributeError, ValueError, TypeError):
        return None
    if num not in EPHEMERIS_MESSAGES:
        return None
    if num == 1020:
        return _glonass(msg, near)
    where = f"RTCM {num}"
    spec = {1019: _GPS, 1044: _QZS, 1042: _BDS, 1045: _GAL_F, 1046: _GAL_I}[num]
    f = _fields(msg, spec, where)
    sys = {1019: "G", 1044: "J", 1042: "C", 1045: "E", 1046: "E"}[num]
    prn = int(f["prn"])
    max_prn = {"G": 32, "J": 10, "C": 63, "E": 36}[sys]
    _check(1 <= prn <= max_prn, where, "satellite id", prn)
    sat = f"{sys}{prn:02d}"
    where = f"{where} {sat}"
    _check(f["toe"] < SECONDS_IN_WEEK, where, "toe", f["toe"])
    _check(f["toc"] < SECONDS_IN_WEEK, where, "toc", f["toc"])
    _check(1000.0 < f["sqrt_a"] < 10000.0, where, "sqrt_a", f["sqrt_a"])
    _check(0.0 <= f["e"] < 0.5, where, "e", f["e"])
    wn = int(f["week"])
    if sys in "GJ":
        week = resolve_week(wn, 1024, near)
    elif sys == "E":
        week = resolve_week(wn, 4096, near, offset=GAL_WEEK_OFFSET)
    else:
        near_bdt = near - BDT_GPST_OFFSET_S if near is not None else None
        week = resolve_week(wn, 8192, near_bdt, offset=BDT_WEEK_OFFSET)
    shift = BDT_GPST_OFFSET_S if sys == "C" else 0.0
    near_sys = near - shift if near is not None else None
    toe = _toe_time(week, f["toe"], near_sys)
    toc = resolve_tow(f["toc"], toe)
    extra: dict = {}
    if sys in "GJ":
        extra["ura_m"] = ura_m(int(f["ura"]))
        extra["fit_h"] = (6.0 if f["fit"] else 4.0) if sys == "G" else (4.0 if f["fit"] else 2.0)
        extra["health"] = int(f["health"])
    elif sys == "C":
        extra.update(ura_m=ura_m(int(f["ura"])), tgd2=f["tgd2"], health=int(f["health"]))
    else:
        extra["ura_m"] = galileo_sisa_m(int(f["sisa"]))
        if num == 1045:
            # RINEX health bits 3 (E5a DVS) and 4-5 (E5a HS); data source F/NAV + E5a clock
            extra.update(health=(int(f["dvs_e5a"]) << 3) | (int(f["hs_e5a"]) << 4),
                         data_source=258)
        else:
            extra.update(health=int(f["dvs_e1b"]) | (int(f["hs_e1b"]) << 1)
                         | (int(f["dvs_e5b"]) << 6) | (int(f["hs_e5b"]) << 7),
                         tgd2=f["tgd2"], data_source=517)
    iode = int(f["iode"])
    return KeplerEphemeris(
        sat=sat, iode=iode, iodc=int(f.get("iodc", iode)),
        toe=toe + shift, toc=toc + shift, toe_sys=f["toe"],
        sqrt_a=f["sqrt_a"], e=f["e"], i0=f["i0"], omega0=f["omega0"], omega=f["omega"],
        m0=f["m0"], delta_n=f["delta_n"], idot=f["idot"], omega_dot=f["omega_dot"],
        cuc=f["cuc"], cus=f["cus"], crc=f["crc"], crs=f["crs"], cic=f["cic"], cis=f["cis"],
        af0=f["af0"], af1=f["af1"], af2=f["af2"], tgd=f["tgd"], source=f"RTCM {num}", **extra,
    )


_GLO = {
    "slot": ("DF038", 1), "fcn": ("DF040", 1), "tk": ("DF107", 1), "bn": ("DF108", 1),
    "tb": ("DF110", 1), "vx": ("DF111", _P2[20] * 1e3), "x": ("DF112", _P2[11] * 1e3),
    "ax": ("DF113", _P2[30] * 1e3), "vy": ("DF114", _P2[20] * 1e3), "y": ("DF115", _P2[11] * 1e3),
    "ay": ("DF116", _P2[30] * 1e3), "vz": ("DF117", _P2[20] * 1e3), "z": ("DF118", _P2[11] * 1e3),
    "az": ("DF119", _P2[30] * 1e3), "gamn": ("DF121", _P2[40]), "ln3": ("DF123", 1),
    "taun": ("DF124", _P2[30]), "dtaun": ("DF125", _P2[30]), "en": ("DF126", 1),
    "nt": ("DF129", 1), "more": ("DF131", 1), "n4": ("DF134", 1),
}


def _glonass(msg, near: GPSTime | None) -> GlonassEphemeris:
    where = "RTCM 1020"
    f = _fields(msg, _GLO, where)
    slot = int(f["slot"])
    # slots above 24 are real satellites in test (R26 broadcasts in 2018 data)
    _check(1 <= slot <= 32, where, "satellite slot (DF038)", slot)
    sat = f"R{slot:02d}"
    where = f"{where} {sat}"
    _check(0 <= f["fcn"] <= 20, where, "frequency channel (DF040)", f["fcn"])
    tb = int(f["tb"])
    _check(1 <= tb <= 95, where, "tb (DF110)", tb)
    tk = int(f["tk"])
    tk_h, tk_m, tk_30 = tk >> 7, (tk >> 1) & 0x3F, tk & 1
    _check(tk_h < 24 and tk_m < 60, where, "tk (DF107)", f"{tk_h}:{tk_m}:{30 * tk_30}")
    toe = glonass_toe(int(f["n4"]) if f["more"] else None, int(f["nt"]), tb, near)
    if toe is None:
        raise ValueError(f"{where}: no N4/NT date in the message and no time hint to date tb")
    tof = glonass_tod_to_gpst(None, tk_h * 3600.0 + tk_m * 60.0 + tk_30 * 30.0, toe)
    return GlonassEphemeris(
        sat=sat, iode=tb, fcn=int(f["fcn"]) - 7, toe=toe, tof=tof,
        pos=(f["x"], f["y"], f["z"]), vel=(f["vx"], f["vy"], f["vz"]),
        acc=(f["ax"], f["ay"], f["az"]), taun=f["taun"], gamn=f["gamn"], dtaun=f["dtaun"],
        health=int(f["bn"]) | (int(f["ln3"]) << 1), age_d=int(f["en"]), source="RTCM 1020",
    )


__all__ = ["EPHEMERIS_MESSAGES", "ephemeris_from_rtcm"]
