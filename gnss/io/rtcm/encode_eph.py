"""RTCM3 ephemeris encoders (RTCM 10403.3): 1019 GPS, 1044 QZSS, 1042 BeiDou, 1045/1046 Galileo
F/NAV and I/NAV from :class:`~gnss.models.ephemeris.KeplerEphemeris`, 1020 GLONASS from
:class:`~gnss.models.ephemeris.GlonassEphemeris`. Inverse of :mod:`gnss.io.nav.rtcm_eph`; layouts from
the standard, checked field by field against pyrtcm's parser in tests/test_rtcm_encode.py.
Values outside their field raise ValueError naming the message, satellite and field.
"""

from __future__ import annotations

import datetime as _dt
import math

from gnss.io.nav.common import URA_M, galileo_sisa_m
from gnss.io.rtcm.bitwriter import BitWriter, frame
from gnss.models.ephemeris import GlonassEphemeris, KeplerEphemeris
from gnss.time import BDT_GPST_OFFSET_S, BDT_WEEK_OFFSET, GAL_WEEK_OFFSET, leap_seconds

SC = math.pi  # semicircles -> rad, as the decoders use


def _ura_index(m: float) -> int:
    if not math.isfinite(m):
        return 15
    return next((i for i, v in enumerate(URA_M[:15]) if v >= m - 1e-9), 14)


def _sisa_index(m: float) -> int:
    if not math.isfinite(m):
        return 255
    return min(range(126), key=lambda i: abs(galileo_sisa_m(i) - m))


def _int(v: float, lsb: float, where: str, name: str) -> int:
    if not math.isfinite(v):
        raise ValueError(f"{where}: {name} is not finite")
    return int(round(v / lsb))


# (attribute, width, lsb, signed, semicircles) in message order for the Kepler block
_P = [2.0 ** -k for k in range(70)]


def _kepler_fields(w: BitWriter, e: KeplerEphemeris, spec) -> None:
    for attr, width, lsb, signed, sc in spec:
        v = getattr(e, attr) / SC if sc else getattr(e, attr)
        n = _int(v, lsb, w.where, attr)
        (w.s if signed else w.u)(n, width, attr)


def encode_ephemeris(eph: KeplerEphemeris | GlonassEphemeris, galileo: str = "inav") -> bytes:
    """1019 (GPS), 1044 (QZSS), 1042 (BeiDou), 1046 (Galileo I/NAV, ``galileo="inav"``) or
    1045 (F/NAV) frame of a Keplerian ephemeris, 1020 of a GLONASS one. ValueError for other systems or
    out-of-range values."""
    if isinstance(eph, GlonassEphemeris):
        return _encode_1020(eph)
    sys = eph.sat[0]
    if sys == "G":
        return _encode_1019(eph)
    if sys == "E":
        if galileo not in ("inav", "fnav"):
            raise ValueError(f"galileo={galileo!r}: expected 'inav' or 'fnav'")
        return _encode_gal(eph, 1046 if galileo == "inav" else 1045)
    if sys == "C":
        return _encode_1042(eph)
    if sys == "J":
        return _encode_1044(eph)
    raise ValueError(f"{eph.sat}: no ephemeris encoder for system {sys!r} (GPS, Galileo, BeiDou, "
                     "QZSS, GLONASS)")


def _encode_1019(e: KeplerEphemeris) -> bytes:
    w = BitWriter(f"RTCM 1019 {e.sat}")
    w.u(1019, 12, "DF002")
    w.u(int(e.sat[1:]), 6, "DF009")
    w.u(e.toe.week % 1024, 10, "DF076")
    w.u(_ura_index(e.ura_m), 4, "DF077")
    w.u(1, 2, "DF078")
    w.s(_int(e.idot / SC, _P[43], w.where, "idot"), 14, "DF079")
    w.u(e.iode, 8, "DF071")
    w.u(_int(e.toc.tow, 16.0, w.where, "toc"), 16, "DF081")
    _kepler_fields(w, e, [("af2", 8, _P[55], True, False), ("af1", 16, _P[43], True, False),
                          ("af0", 22, _P[31], True, False)])
    w.u(e.iodc, 10, "DF085")
    _orbit(w, e, _ORBIT_GPS_GAL, 16, 16.0)
    w.s(_int(e.tgd, _P[31], w.where, "tgd"), 8, "DF101")
    w.u(e.health, 6, "DF102")
    w.u(0, 1, "DF103")
    w.u(int(e.fit_h > 4.0), 1, "DF137")
    return frame(w.to_bytes())


def _encode_1044(e: KeplerEphemeris) -> bytes:
    # Same fields as 1019 in another order; toc first, IDOT and the week near the end.
    w = BitWriter(f"RTCM 1044 {e.sat}")
    w.u(1044, 12, "DF002")
    w.u(int(e.sat[1:]), 4, "DF429")
    w.u(_int(e.toc.tow, 16.0, w.where, "toc"), 16, "DF430")
    _kepler_fields(w, e, [("af2", 8, _P[55], True, False), ("af1", 16, _P[43], True, False),
                          ("af0", 22, _P[31], True, False)])
    w.u(e.iode, 8, "DF434")
    _orbit(w, e, _ORBIT_GPS_GAL, 16, 16.0)
    w.s(_int(e.idot / SC, _P[43], w.where, "idot"), 14, "DF450")
    w.u(1, 2, "DF451")
    w.u(e.toe.week % 1024, 10, "DF452")
    w.u(_ura_index(e.ura_m), 4, "DF453")
    w.u(e.health, 6, "DF454")
    w.s(_int(e.tgd, _P[31], w.where, "tgd"), 8, "DF455")
    w.u(e.iodc, 10, "DF456")
    w.u(int(e.fit_h > 2.0), 1, "DF457")   # QZSS: 0 = 2 h, 1 = more
    return frame(w.to_bytes())


# Crs .. Omega_dot, shared by 1019, 1044 and 1045/1046 (toe is inserted after sqrt_a).
_ORBIT_GPS_GAL = [("crs", 16, _P[5], True, False), ("delta_n", 16, _P[43], True, True),
                  ("m0", 32, _P[31], True, True), ("cuc", 16, _P[29], True, False),
                  ("e", 32, _P[33], False, False), ("cus", 16, _P[29], True, False),
                  ("sqrt_a", 32, _P[19], False, False), ("@toe", 0, 0, False, False),
                  ("cic", 16, _P[29], True, False), ("omega0", 32, _P[31], True, True),
                  ("cis", 16, _P[29], True, False), ("i0", 32, _P[31], True, True),
                  ("crc", 16, _P[5], True, False), ("omega", 32, _P[31], True, True),
                  ("omega_dot", 24, _P[43], True, True)]


def _orbit(w: BitWriter, e: KeplerEphemeris, spec, toe_width: int, toe_lsb: float) -> None:
    for item in spec:
        if item[0] == "@toe":
            w.u(_int(e.toe_sys, toe_lsb, w.where, "toe"), toe_width, "toe")
        else:
            _kepler_fields(w, e, [item])


def _encode_gal(e: KeplerEphemeris, msg: int) -> bytes:
    w = BitWriter(f"RTCM {msg} {e.sat}")
    w.u(msg, 12, "DF002")
    w.u(int(e.sat[1:]), 6, "DF252")
    w.u((e.toe.week - GAL_WEEK_OFFSET) % 4096, 12, "DF289")
    w.u(e.iode, 10, "DF290")
    w.u(_sisa_index(e.ura_m), 8, "SISA")
    w.s(_int(e.idot / SC, _P[43], w.where, "idot"), 14, "DF292")
    w.u(_int(e.toc.tow, 60.0, w.where, "toc"), 14, "DF293")
    _kepler_fields(w, e, [("af2", 6, _P[59], True, False), ("af1", 21, _P[46], True, False),
                          ("af0", 31, _P[34], True, False)])
    _orbit(w, e, _ORBIT_GPS_GAL, 14, 60.0)
    w.s(_int(e.tgd, _P[32], w.where, "BGD E1/E5a"), 10, "DF312")
    h = e.health
    if msg == 1045:
        w.u((h >> 4) & 3, 2, "DF314")
        w.u((h >> 3) & 1, 1, "DF315")
        w.u(0, 7, "reserved")
    else:
        tgd2 = e.tgd2 if math.isfinite(e.tgd2) else 0.0
        w.s(_int(tgd2, _P[32], w.where, "BGD E5b/E1"), 10, "DF313")
        w.u((h >> 7) & 3, 2, "DF316")
        w.u((h >> 6) & 1, 1, "DF317")
        w.u((h >> 1) & 3, 2, "DF287")
        w.u(h & 1, 1, "DF288")
        w.u(0, 2, "reserved")
    return frame(w.to_bytes())


_ORBIT_BDS = [("crs", 18, _P[6], True, False), ("delta_n", 16, _P[43], True, True),
              ("m0", 32, _P[31], True, True), ("cuc", 18, _P[31], True, False),
              ("e", 32, _P[33], False, False), ("cus", 18, _P[31], True, False),
              ("sqrt_a", 32, _P[19], False, False), ("@toe", 0, 0, False, False),
              ("cic", 18, _P[31], True, False), ("omega0", 32, _P[31], True, True),
              ("cis", 18, _P[31], True, False), ("i0", 32, _P[31], True, True),
              ("crc", 18, _P[6], True, False), ("omega", 32, _P[31], True, True),
              ("omega_dot", 24, _P[43], True, True)]


def _encode_1042(e: KeplerEphemeris) -> bytes:
    w = BitWriter(f"RTCM 1042 {e.sat}")
    toe_bdt = e.toe - BDT_GPST_OFFSET_S
    toc_bdt = e.toc - BDT_GPST_OFFSET_S
    w.u(1042, 12, "DF002")
    w.u(int(e.sat[1:]), 6, "DF488")
    w.u((toe_bdt.week - BDT_WEEK_OFFSET) % 8192, 13, "DF489")
    w.u(_ura_index(e.ura_m), 4, "DF490")
    w.s(_int(e.idot / SC, _P[43], w.where, "idot"), 14, "DF491")
    w.u(e.iode % 32, 5, "DF492")
    w.u(_int(toc_bdt.tow, 8.0, w.where, "toc"), 17, "DF493")
    _kepler_fields(w, e, [("af2", 11, _P[66], True, False), ("af1", 22, _P[50], True, False),
                          ("af0", 24, _P[33], True, False)])
    w.u(e.iodc % 32, 5, "DF497")
    _orbit(w, e, _ORBIT_BDS, 17, 8.0)
    w.s(_int(e.tgd, 1e-10, w.where, "TGD1"), 10, "DF513")
    tgd2 = e.tgd2 if math.isfinite(e.tgd2) else 0.0
    w.s(_int(tgd2, 1e-10, w.where, "TGD2"), 10, "DF514")
    w.u(e.health & 1, 1, "DF515")
    return frame(w.to_bytes())


def _sm(w: BitWriter, v: float, lsb: float, width: int, name: str) -> None:
    """GLONASS sign-magnitude field: sign bit (1 = negative), then |v| / lsb."""
    n = _int(v, lsb, w.where, name)
    if abs(n) >= 1 << (width - 1):
        raise ValueError(f"{w.where}: {name} = {v!r} does not fit {width} sign-magnitude bits")
    w.u((1 << (width - 1) if n < 0 else 0) | abs(n), width, name)


def _moscow(t) -> _dt.datetime:
    """Moscow time (UTC + 3 h) of a GPST instant."""
    return (t - leap_seconds(t.to_datetime()) + 10800.0).to_datetime()


def _encode_1020(e: GlonassEphemeris) -> bytes:
    w = BitWriter(f"RTCM 1020 {e.sat}")
    toe, tof = _moscow(e.toe), _moscow(e.tof)
    tb_s = toe.hour * 3600 + toe.minute * 60 + toe.second
    if tb_s % 900 or not 1 <= tb_s // 900 <= 95:
        raise ValueError(f"{w.where}: toe {e.toe.iso()} is not a tb (quarter hour 1..95 of "
                         "the Moscow day)")
    if tof.second % 30 or tof.microsecond:
        raise ValueError(f"{w.where}: tk {tof.time()} is not on the 30 s grid")
    start = _dt.datetime(1996 + 4 * ((toe.year - 1996) // 4), 1, 1)
    n4 = (toe.year - 1996) // 4 + 1
    nt = (toe.date() - start.date()).days + 1
    w.u(1020, 12, "DF002")
    w.u(int(e.sat[1:]), 6, "DF038")
    w.u(e.fcn + 7, 5, "DF040")
    w.u(0, 1, "DF104")
    w.u(0, 1, "DF105")
    w.u(0, 2, "DF106")
    w.u((tof.hour << 7) | (tof.minute << 1) | (tof.second // 30), 12, "DF107")
    w.u(e.health & 1, 1, "DF108")
    w.u(0, 1, "DF109")
    w.u(tb_s // 900, 7, "DF110")
    for k, axis in enumerate("xyz"):
        _sm(w, e.vel[k] / 1e3, 2.0 ** -20, 24, f"v{axis}")
        _sm(w, e.pos[k] / 1e3, 2.0 ** -11, 27, axis)
        _sm(w, e.acc[k] / 1e3, 2.0 ** -30, 5, f"a{axis}")
    w.u(0, 1, "DF120")
    _sm(w, e.gamn, 2.0 ** -40, 11, "gamma_n")
    w.u(0, 2, "DF122")
    w.u((e.health >> 1) & 1, 1, "DF123")
    _sm(w, e.taun, 2.0 ** -30, 22, "tau_n")
    _sm(w, e.dtaun, 2.0 ** -30, 5, "delta tau_n")
    w.u(e.age_d, 5, "DF126")
    w.u(0, 1, "DF127")
    w.u(0, 4, "DF128")
    w.u(nt, 11, "DF129")
    w.u(1, 2, "DF130")        # GLONASS-M
    w.u(1, 1, "DF131")        # N4 etc. below are valid
    w.u(0, 11, "DF132")
    w.u(0, 32, "DF133")
    w.u(n4, 5, "DF134")
    w.u(0, 22, "DF135")
    w.u(0, 1, "DF136")
    w.u(0, 7, "reserved")
    return frame(w.to_bytes())
