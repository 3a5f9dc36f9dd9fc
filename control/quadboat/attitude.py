"""Attitude-command correction for vertical acceleration (thesis 4.15)."""
from __future__ import annotations

import numpy as np

G = 9.81


def correct_attitude(phi: float, theta: float, vz_dot: float, limit: float | None = None):
    """Corrected (phi', theta') that give the horizontal acceleration the
    horizontal MPC planned with v_z' = 0 while the drone accelerates vertically.

    theta' = atan(g/(g + vz_dot) tan theta), phi' = atan(cos theta'/cos theta g/(g + vz_dot) tan phi).
    vz_dot in m/s^2 must keep g + vz_dot > 0. With ``limit`` (rad) the result is
    saturated; returns (phi', theta', saturated).
    """
    if not G + vz_dot > 0.1:
        raise ValueError(f"vertical acceleration {vz_dot} m/s^2 leaves no thrust margin for the attitude correction")
    s = G / (G + vz_dot)
    th2 = np.arctan(s * np.tan(theta))
    ph2 = np.arctan(np.cos(th2) / np.cos(theta) * s * np.tan(phi))
    sat = False
    if limit is not None:
        sat = abs(ph2) > limit or abs(th2) > limit
        ph2, th2 = float(np.clip(ph2, -limit, limit)), float(np.clip(th2, -limit, limit))
    return float(ph2), float(th2), bool(sat)
