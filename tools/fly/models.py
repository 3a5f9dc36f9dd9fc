"""The vehicle's closed-loop model the landing controller plans with (control.quadboat.model.
QuadParams: attitude responses, vertical-speed response, drag), by name or from a TOML file.

* ``m100``: the DJI Matrice 100 of thesis Table C.1 (the simulator's vehicle).
* ``arducopter-sitl``: ArduCopter 4.7-dev SITL (``--model +``, copter.parm), identified from
  coopland fly's own flight logs (two landings at 1.5 and 3 m/s, 310 controller samples): roll
  9.3 rad/s at damping 0.93, pitch 9.9 rad/s at 0.97 (gains 1.0, 2 and 1.3 mrad RMS residual),
  vertical speed a first-order lag of 0.8 s (its climb rate is accel-limited at WPNAV_ACCEL_Z,
  0.13 m/s RMS residual), linear drag 0.31 1/s (the pitch it holds at 2 and 3 m/s).

A TOML file holds QuadParams fields at the top level or under ``[quad]``, e.g.
``w_phi = 9.3``; unknown keys and non-numbers are refused naming the file and the key.
"""
from __future__ import annotations

import math
import tomllib
from dataclasses import fields, replace
from pathlib import Path

from control.quadboat.model import QuadParams

MODELS = {
    "m100": QuadParams(),
    "arducopter-sitl": QuadParams(k_phi=1.0, w_phi=9.3, xi_phi=0.93, k_theta=1.0, w_theta=9.9, xi_theta=0.97,
                                  tau_w=0.8, kd_x=0.31, kd_y=0.31),
}


def load_model(spec: str) -> QuadParams:
    """A model name of MODELS or a TOML file path; ValueError naming what is wrong."""
    if spec in MODELS:
        return MODELS[spec]
    p = Path(spec)
    if not p.is_file():
        raise ValueError(f"--model {spec!r}: neither a model name ({', '.join(MODELS)}) nor a file")
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise ValueError(f"{p}: not a TOML file: {exc}") from None
    data = data.get("quad", data)
    known = {f.name for f in fields(QuadParams)}
    bad = sorted(set(data) - known)
    if bad:
        raise ValueError(f"{p}: unknown key(s) {', '.join(bad)}; QuadParams has {', '.join(sorted(known))}")
    for k, v in data.items():
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
            raise ValueError(f"{p}: {k} = {v!r} must be a finite number >= 0")
    return replace(QuadParams(), **{k: float(v) for k, v in data.items()})
