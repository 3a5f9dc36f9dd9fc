"""Simulated u-blox rover/base log pairs as files, the way u-blox RTK users record them.

The rover logs UBX (MON-VER, then RXM-RAWX each epoch); the base logs its RXM-RAWX *and* the
RTCM3 it sends to the rover (1005, ephemerides, MSM7) into the same file, so one base
receiver appears twice, in two protocols. By default the MSM7 phase-range rates carry the
Doppler's sign instead of RTCM's: what the u-blox F9P base log in ``../shared/data``
(pygnssutils/pygpsdata-rtcm3.log) shows on 97 % of its signals. Single frequency GPS +
GLONASS, as a NEO-M8P tracks. Used by the tests and benchmarks/rtk_matrix.py.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gnss.geodesy import enu_to_ecef, geodetic_to_ecef
from gnss.io.rinex.nav_writer import write_rinex_nav
from gnss.sim.constellation import make_constellation
from gnss.sim.observations import ObservationSimulator
from gnss.sim.receiver import ErrorModel
from gnss.sim.stream import RtcmStreamer, StreamOptions, UbxStreamer
from gnss.sim.trajectory import drive_path
from gnss.time import GPSTime

M8P_SIGNALS = {"G": ("1C",), "R": ("1C",)}
T0 = GPSTime(2410, 36000.0)


@dataclass(frozen=True)
class UbloxPair:
    """Files of one simulated pair and the rover truth: ``times`` [s GPST, true reception
    time] and ``pos`` (n, 3) ECEF [m]; ``base_ecef`` the base antenna [m]; ``static`` whether
    the rover stands still."""

    rover: Path
    base: Path
    nav: Path
    base_ecef: tuple[float, float, float]
    times: np.ndarray
    pos: np.ndarray
    static: bool

    def truth_at(self, t: np.ndarray) -> np.ndarray:
        """Rover ECEF [m] at GPST seconds ``t`` (linear between the epochs)."""
        t = np.asarray(t, float)
        return np.column_stack([np.interp(t, self.times, self.pos[:, k]) for k in range(3)])


def write_ublox_pair(out_dir, kind: str = "static", seconds: int = 1200, seed: int = 7,
                     msm_rate_sign: int = -1, interval_s: float = 1.0) -> UbloxPair:
    """Write ``rover.ubx``, ``base.ubx`` (RAWX + RTCM3 MSM7 of one receiver) and ``nav.rnx``
    into ``out_dir``. ``kind`` "static": the rover 1.2 km from the base on a pole; "drive":
    a car lapping a 3 km distant track at 20 m/s, under two bridges (all satellites lost for
    3 s) and along two streets between buildings (satellites below 35-40 deg lost for
    40-60 s), with cycle slips, short losses of single satellites and half-cycle
    acquisition. Deterministic in ``seed``."""
    if kind not in ("static", "drive"):
        raise ValueError(f"kind {kind!r}: expected 'static' or 'drive'")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    base = geodetic_to_ecef([math.radians(47.4), math.radians(8.5), 450.0])
    const = make_constellation(T0, "GR", seed=seed)
    t0 = T0.seconds
    em_b = ErrorModel(code_sigma_m=0.5, multipath_code_m=1.0, multipath_phase_m=0.005,
                      multipath_tau_s=120.0)
    if kind == "static":
        rover = enu_to_ecef([1000.0, 600.0, 8.0], base)
        em_r = ErrorModel(code_sigma_m=0.6, multipath_code_m=1.5, multipath_phase_m=0.008,
                          multipath_tau_s=90.0, slip_rate=5e-4)
    else:
        rover = drive_path(base, T0, centre_enu=(3000.0, 1000.0, 0.0), speed_mps=20.0)
        blk = tuple((t0 + a, t0 + a + d, e) for a, d, e in
                    ((150, 3, 90), (330, 40, 40), (560, 3, 90), (760, 60, 35)))
        em_r = ErrorModel(code_sigma_m=0.8, phase_sigma_m=0.004, multipath_code_m=2.0,
                          multipath_phase_m=0.015, multipath_tau_s=10.0, slip_rate=5e-3,
                          outage_rate=5e-3, outage_mean_s=3.0, blockages=blk,
                          half_cycle_s=2.0)
    sim = ObservationSimulator(const, {"base": base, "rover": rover},
                               {"base": em_b, "rover": em_r}, seed=seed,
                               signals=M8P_SIGNALS, sisre_m=0.5)
    n = int(round(seconds / interval_s))
    eps = sim.run(T0, n, interval_s)
    rtcm = RtcmStreamer(const, 0, StreamOptions(station_ecef=tuple(base), systems="GR",
                                                date_message=False, rate_sign=msm_rate_sign))
    ubx_b, ubx_r = UbxStreamer(), UbxStreamer()
    with open(out / "base.ubx", "wb") as fb, open(out / "rover.ubx", "wb") as fr:
        for sb, sr in zip(eps["base"], eps["rover"]):
            fb.write(ubx_b.encode(sb) + rtcm.encode(sb))
            fr.write(ubx_r.encode(sr))
    write_rinex_nav(out / "nav.rnx", sim.store(T0, T0 + n * interval_s))
    times = np.array([e.truth.t_true.seconds for e in eps["rover"]])
    pos = np.array([e.truth.pos for e in eps["rover"]])
    return UbloxPair(out / "rover.ubx", out / "base.ubx", out / "nav.rnx", tuple(base), times,
                     pos, kind == "static")
