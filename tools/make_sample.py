"""Generate the project's bundled default input in ``data/``: a deterministic two-receiver RTCM3
scenario made by the project's own simulator (:mod:`gnss.sim`) and encoder
(:mod:`gnss.io.rtcm.encode`).

120 s at 1 Hz from 2026-03-15 10:00:00 GPST, GPS L1C/L2W + Galileo E1C/E5Q + BeiDou B1I/B2I:

* ``sample_base.rtcm3``: a static base (station 101) at :data:`BASE_ECEF` — 1013 (dates the
  stream), 1005 every 10 s, MSM7 every epoch, ephemerides (1019/1046/1042) of the tracked
  satellites when first tracked and every 60 s (:class:`gnss.sim.stream.RtcmStreamer`).
* ``sample_rover.rtcm3``: a boat antenna (station 202) circling 25-42 m from the base with
  heave and sway — 1013, MSM7 and ephemerides; cycle slips and outages injected.
* Both: ionosphere and troposphere, 0.3 m signal-in-space error (common to the two receivers),
  noise and multipath (stronger on the boat), separate receiver clocks.
* ``sample_truth.csv``: per epoch the GPST tag (week, tow), the rover and base ECEF [m] at their
  true reception times, and both receiver clock biases [s].

Run ``python -m tools.make_sample [--out DIR]``; the output is byte-identical on every run
(tests/test_sim_sample.py checks the committed files against a fresh run).
"""

from __future__ import annotations

import argparse
import datetime as _dt
import io
import math
import sys
from pathlib import Path

import numpy as np


from gnss.geodesy import geodetic_to_ecef
from gnss.sim.constellation import make_constellation
from gnss.sim.observations import ObservationSimulator
from gnss.sim.receiver import ErrorModel
from gnss.sim.stream import RtcmStreamer, StreamOptions
from gnss.sim.trajectory import boat_path
from gnss.solution.output import format_time, pos_header
from gnss.time import GPSTime

SEED = 20260315
T0 = GPSTime.from_datetime(_dt.datetime(2026, 3, 15, 10, 0, 0))
N_EPOCHS = 120
SYSTEMS = "GEC"
BASE_ID, ROVER_ID = 101, 202
# A pier in the Trondheim fjord; rounded to the 0.1 mm of RTCM 1005 so the message is exact.
BASE_ECEF = np.round(geodetic_to_ecef([math.radians(63.4400), math.radians(10.4000), 42.0]), 4)
ROVER_CENTRE_ENU = (30.0, 15.0, -2.0)
SISRE_M = 0.3   # broadcast orbit/clock error [m], common to both receivers
FILES = ("sample_base.rtcm3", "sample_rover.rtcm3", "sample_truth.csv", "sample_truth.pos")

BASE_ERRORS = ErrorModel(multipath_code_m=0.3, multipath_phase_m=0.003)
ROVER_ERRORS = ErrorModel(multipath_code_m=0.8, multipath_phase_m=0.006, slip_rate=1.0 / 2500,
                          outage_rate=1.0 / 2500, outage_mean_s=6.0)


def build_sample() -> dict[str, bytes]:
    """The sample files' contents by file name (deterministic)."""
    const = make_constellation(T0, SYSTEMS, seed=SEED)
    rover = boat_path(BASE_ECEF, T0, centre_enu=ROVER_CENTRE_ENU, radius_m=8.0, speed_mps=1.2)
    sim = ObservationSimulator(const, {"base": BASE_ECEF, "rover": rover},
                               {"base": BASE_ERRORS, "rover": ROVER_ERRORS}, seed=SEED,
                               station_ids={"base": BASE_ID, "rover": ROVER_ID}, sisre_m=SISRE_M)
    streams = {
        "base": RtcmStreamer(const, BASE_ID, StreamOptions(station_ecef=tuple(BASE_ECEF),
                                                           systems=SYSTEMS)),
        "rover": RtcmStreamer(const, ROVER_ID, StreamOptions(systems=SYSTEMS)),
    }
    out: dict[str, list[bytes]] = {"base": [], "rover": []}
    truth = io.StringIO()
    # the rover truth also as an RTKLIB xyz .pos trajectory, so `coopland report --truth` reads it
    truth_pos = io.StringIO()
    truth_pos.write(pos_header("xyz", "tow", program="tools/make_sample.py (rover truth)",
                               ref_pos=BASE_ECEF))
    truth.write("gpst_week,gpst_tow,rover_x_m,rover_y_m,rover_z_m,base_x_m,base_y_m,base_z_m,"
                "rover_clock_s,base_clock_s\n")
    for k in range(N_EPOCHS):
        t = T0 + float(k)
        sims = sim.step(t)
        for name in ("base", "rover"):
            out[name].append(streams[name].encode(sims[name]))
        r, b = sims["rover"].truth, sims["base"].truth
        truth.write(f"{t.week},{t.tow:.3f},{r.pos[0]:.4f},{r.pos[1]:.4f},{r.pos[2]:.4f},"
                    f"{b.pos[0]:.4f},{b.pos[1]:.4f},{b.pos[2]:.4f},{r.clock_s:.12e},"
                    f"{b.clock_s:.12e}\n")
        truth_pos.write(f"{format_time(t, 'tow')} {r.pos[0]:14.4f} {r.pos[1]:14.4f} "
                        f"{r.pos[2]:14.4f}   1  99" + f" {0.0:8.4f}" * 6 + f" {0.0:6.2f} {0.0:6.1f}\n")
    return {FILES[0]: b"".join(out["base"]), FILES[1]: b"".join(out["rover"]),
            FILES[2]: truth.getvalue().encode("ascii"),
            FILES[3]: truth_pos.getvalue().encode("ascii")}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default=str(Path(__file__).resolve().parent.parent / "data"),
                    help="output directory (default: the project's data/)")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    for name, content in build_sample().items():
        (out / name).write_bytes(content)
        print(f"{out / name}: {len(content)} bytes")
    return 0


if __name__ == "__main__":
    sys.exit(main())
