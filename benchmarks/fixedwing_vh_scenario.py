"""VH-MPC in the `fixedwing-car` scenario (thesis 7.5, Figs 7.9 / 7.14) on the identified-model
plant with the full loop (GNSS error model, link, filter, supervisor):

* landing time against the initial horizon guess (Fig 7.14): the same starts flown with the
  controller's time-to-rendezvous guess scaled by 0.5, 1, 2 and 3 (the guess is used only
  on the first sample; afterwards the horizon is warm-started from the previous optimum);
* overshoot (Fig 7.9) of the relative position past the car, VH-MPC against the fixed-horizon
  MPC (dx, dy weight 5) from the same starts and seeds. From starts closer than ~35 m the
  UAV cannot avoid passing the car (the car at 10 m/s needs ~6 s to reach the UAV's 15 m/s
  minimum speed, tau_a 10 s), so the far starts (dx0 <= -60 m) are reported apart.

Deterministic (seeded; no wall-clock budgets). Last line: one JSON object.
"""
from __future__ import annotations

import json
import sys
import time
from pathlib import Path

# the project root before this folder (benchmarks/estimation.py would shadow the package)
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import numpy as np  # noqa: E402

import tools.sim.fixedwing.engine as engine  # noqa: E402
from tools.sim.engine import Start  # noqa: E402
from tools.sim.fixedwing.scenario import FIXEDWING_SCENARIOS  # noqa: E402
from tools.sim.montecarlo import run_seed  # noqa: E402

SC = FIXEDWING_SCENARIOS["fixedwing-car"]
GUESS_SCALES = (0.5, 1.0, 2.0, 3.0)
STARTS = [(-80.0, 10.0), (-70.0, -12.0), (-60.0, 4.0), (-45.0, -8.0), (-30.0, 12.0), (-15.0, -5.0)]


def _run(controller, start, seed, scale=1.0):
    make = engine.make_fw_controller

    def scaled(*a, **kw):
        c, h = make(*a, **kw)
        if scale != 1.0:
            g = c._horizontal_guess
            c._horizontal_guess = lambda x: int(np.clip(round(scale * g(x)), c.hz.cfg.N_min, c.hz.cfg.N_max))
        return c, h

    engine.make_fw_controller = scaled
    try:
        return engine.run_fixedwing_landing(SC, controller, seed=seed, start=Start(*start, SC.uav_height, SC.uav_speed),
                                            plant="model")
    finally:
        engine.make_fw_controller = make


def overshoot(r, start):
    """Largest excursion (m) of dx, dy past 0 to the side opposite the start."""
    out = 0.0
    for key, x0 in (("dx", start[0]), ("dy", start[1])):
        s = np.sign(x0)
        if s != 0 and r.trace[key].size:
            out = max(out, float(np.max(-s * r.trace[key], initial=0.0)))
    return out


def main():
    t0 = time.perf_counter()
    out = {"starts": STARTS, "guess_scales": GUESS_SCALES}
    guess = {}
    for i, st in enumerate(STARTS):
        seed = run_seed(7, i)
        row = []
        for s in GUESS_SCALES:
            r = _run("vhmpc", st, seed, s)
            row.append(round(r.touchdown_t, 3) if r.landed and r.first_attempt else None)
        guess[str(st)] = row
        ok = [t for t in row if t is not None]
        print(f"start {st}: landing time by guess scale {GUESS_SCALES}: {row} "
              f"(spread {max(ok) - min(ok):.2f} s)" if ok else f"start {st}: no landing {row}")
    spreads = [max(v) - min(v) for v in guess.values() if None not in v]
    out["landing_time_s_by_guess"] = guess
    out["all_landed_first_attempt"] = all(None not in v for v in guess.values())
    out["landing_time_spread_s_max"] = round(max(spreads), 3) if spreads else None
    out["landing_time_spread_s_median"] = round(float(np.median(spreads)), 3) if spreads else None
    ov = {"mpc": [], "vhmpc": []}
    for i, st in enumerate(STARTS):
        seed = run_seed(7, i)
        for c in ov:
            r = _run(c, st, seed)
            ov[c].append(round(overshoot(r, st), 3) if r.landed else None)
    far = [i for i, st in enumerate(STARTS) if st[0] <= -60.0]
    for c, v in ov.items():
        print(f"{c}: overshoot (m) per start {v}")
        out[f"overshoot_m_{c}"] = v
        vals = [v[i] for i in far if v[i] is not None]
        out[f"overshoot_m_far_max_{c}"] = max(vals) if vals else None
    out["wall_s"] = round(time.perf_counter() - t0, 1)
    print(json.dumps(out))


if __name__ == "__main__":
    main()
