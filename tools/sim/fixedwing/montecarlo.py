"""Monte Carlo of the `fixedwing-car` scenario and its summary.json object: the fields of
tools.sim.montecarlo.summarize (touchdown requirements of the fixed-wing: w >= v0 gamma_td
(3.11 / 4.2.4) and the landing area dl) plus the fixed-wing ones."""
from __future__ import annotations

import math

import numpy as np

from tools.sim.montecarlo import _f, run_calls, run_record, run_seed, summarize
from tools.sim.fixedwing.controllers import EVAL_ZONE, fw_setup
from tools.sim.fixedwing.engine import FwRunResult, run_fixedwing_landing
from tools.sim.fixedwing.scenario import FixedWingScenario


def touchdown_requirements(sc: FixedWingScenario) -> tuple[float, float, float]:
    """(w_td m/s, gamma_td rad, err_max m): the touchdown constraint linearized about the
    reference speed (4.2.4: w_td = v0 gamma_td), and the landing area half-width dl."""
    s = fw_setup(sc.ctrl_dt, sc.accel_limit)
    gamma_td = math.radians(-2.0)
    return s.v_ref * gamma_td, gamma_td, EVAL_ZONE.dl


def run_fw_seeds(sc: FixedWingScenario, controller: str, seed: int, runs: int, plant: str | None = None,
                 progress=None, record: bool = True, jobs: int = 1) -> list[FwRunResult]:
    """`runs` landings; run k uses seed run_seed(seed, k), as the quad-boat Monte Carlo
    (jobs > 1: shared by that many worker processes, same results)."""
    return run_calls(run_fixedwing_landing, [((sc, controller), dict(seed=run_seed(seed, k), plant=plant,
                                                                     record=record)) for k in range(runs)],
                     jobs, progress)


def summarize_fw(sc: FixedWingScenario, results: list[FwRunResult], wall_s: float | None = None) -> dict:
    w_td, gamma_td, err_max = touchdown_requirements(sc)
    s = summarize(results, wall_s, vz_min=w_td, err_max=err_max)
    landed = [r for r in results if r.landed]
    gam = [r.touchdown_gamma for r in landed]
    s.update({
        "plant": sorted({r.plant for r in results}),
        "touchdown_vz_required_mps": round(w_td, 4),
        "touchdown_err_required_m": err_max,
        "touchdown_gamma_min_deg": _f(math.degrees(min(gam))) if gam else None,
        "touchdown_gamma_ok": int(sum(g >= gamma_td for g in gam)),
        "touchdown_gamma_required_deg": round(math.degrees(gamma_td), 3),
        "touchdown_constraint_met": int(sum(r.touchdown_vz >= w_td for r in landed)),
        "crashes": int(sum(r.crashed for r in results)),
        "runway_violations": int(sum(r.runway_violation for r in results)),
        "runway_used_m_max": _f(max((r.runway_used_m for r in landed), default=None)),
        "car_offset_m_max": _f(max((r.max_car_offset_m for r in results), default=None)),
        "time_to_land_s_p90": _f(np.percentile([r.touchdown_t for r in landed], 90)) if landed else None,
    })
    return s


def fw_run_record(r: FwRunResult) -> dict:
    d = run_record(r)
    gam = None if r.touchdown_gamma is None else math.degrees(r.touchdown_gamma)
    d.update(plant=r.plant, touchdown_gamma_deg=_f(gam),
             touchdown_radius_m=_f(r.touchdown_radius), runway_used_m=_f(r.runway_used_m), crashed=r.crashed,
             runway_violation=r.runway_violation)
    return d
