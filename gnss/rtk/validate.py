"""Checks a fixed RTK solution must pass (:mod:`gnss.rtk.fixing`).

* :func:`residual_outliers`: the fixed solution's phase double-difference residuals within 4
  sigma (RTKLIB's valpos), evaluated linearly about the epoch's linearization point.
* :func:`fixed_float_distance`: the fixed position against the float one in the metric of
  their difference's covariance P_float - P_fixed (what conditioning on correct integers
  gives): a fix far outside the float's own uncertainty contradicts the data.
* :func:`jump_distance`: between consecutive fixes the offset fixed - float must not jump.
  The float filter follows the antenna through the velocity state and the continuous phases;
  an integer set that changes under it moves the fixed solution against the float.
* :class:`CodeMonitor`: the code double differences around the fixed solutions, accumulated
  over time. Once held, a wrong integer set also drags the float along (both then agree), and
  new satellites join it consistently; only the code, which carries no ambiguity, still sees
  the offset. Code errors are correlated over tens of seconds (multipath), so each epoch adds
  the information of dt / (2 tau) independent ones and old epochs fade over 20 tau. The code
  variance model of the filter is only a model (RTKLIB's code/phase ratio): the test scales it
  by the a-posteriori variance factor of the same residuals (after the correction is
  removed), floored at VAR_FACTOR_MIN, so it is as sharp as the receiver's code allows.
  GLONASS code is left out: its inter-frequency biases differ between receiver makes by
  metres and do not cancel in double differences.
"""

from __future__ import annotations

import math

import numpy as np

from gnss.rtk.dd import SingleDiff, dd_covariance

_FLOOR_M2 = 1e-6  # (1 mm)^2 added to difference covariances (held fixes make them ~0)
VAR_FACTOR_MIN = 0.05  # the code is never taken to be better than 0.22 x its model sigma


def residual_outliers(sd: SingleDiff, dd: dict, xa: np.ndarray) -> list[str]:
    """Satellites whose fixed-solution phase DD residual exceeds 4 sigma, worst first
    (empty: the fix passes)."""
    if dd["n_l"] == 0:
        return []
    if "dd_l" in dd:   # from dd_system: the same products, formed once
        res = dd["dd_l"] - dd["los_l"] @ (xa[:3] - dd["xlin"]) - dd["Hamb"] @ xa
    else:
        Dl = dd["Dl"]
        res = Dl @ sd.sd_l - (Dl @ (-sd.los)) @ (xa[:3] - dd["xlin"]) - dd["Hamb"] @ xa
    w = res ** 2 / (16.0 * dd["var_l"])
    bad = np.flatnonzero(w > 1.0)
    names = [str(sd.sat[dd["rows_l"][j]]) for j in bad[np.argsort(-w[bad])]]
    return list(dict.fromkeys(names))


def fixed_float_distance(x: np.ndarray, P: np.ndarray, xa: np.ndarray, Pa: np.ndarray) -> float:
    """Mahalanobis distance (sigma units, 3 dof) of the fixed position from the float one."""
    d = xa[:3] - x[:3]
    Q = P[:3, :3] - Pa[:3, :3]
    Q = 0.5 * (Q + Q.T) + np.eye(3) * _FLOOR_M2
    try:
        return float(math.sqrt(max(float(d @ np.linalg.solve(Q, d)), 0.0)))
    except np.linalg.LinAlgError:
        return math.inf


def largest_variance(cov: np.ndarray) -> float:
    """Largest eigenvalue of a (symmetrized) covariance, floored at 0 [its units]."""
    return max(float(np.linalg.eigvalsh(0.5 * (cov + cov.T))[-1]), 0.0)


def jump_distance(offset: np.ndarray, cov: np.ndarray, prev: np.ndarray, prev_cov: np.ndarray,
                  k: float, floor_m: float, var: float | None = None,
                  prev_var: float | None = None) -> tuple[float, float]:
    """(|offset - prev| [m], tolerance k sigma + floor [m]) of the fixed-minus-float offsets
    of this fix and the previous one, with their covariances (largest eigenvalues; ``var``,
    ``prev_var``: those :func:`largest_variance` gave already)."""
    jump = float(np.linalg.norm(offset - prev))
    var = (largest_variance(cov) if var is None else var) + \
        (largest_variance(prev_cov) if prev_var is None else prev_var)
    return jump, k * math.sqrt(var) + floor_m


class CodeMonitor:
    """Code double differences around the fixed solutions over time (module docstring).

    ``add`` returns '' or why the fixes disagree with the code: the accumulated correction mu
    the code asks for is beyond ``sigma`` of its own uncertainty *and* longer than ``min_m``.
    ``tau_s``: correlation time of code errors [s]."""

    MIN_SAMPLES = 3.0   # independent samples (sum of dt / 2 tau) before the test may fire

    def __init__(self, sigma: float, min_m: float, tau_s: float) -> None:
        self.sigma, self.min_m, self.tau = sigma, min_m, tau_s
        self.reset()

    def reset(self) -> None:
        self.info = np.zeros((3, 3))
        self.b = np.zeros(3)
        self.vv = 0.0       # sum of squared whitened residuals (weighted, faded)
        self.dof = 0.0      # their number minus the 3 estimated
        self.samples = 0.0
        self._t: float | None = None
        self.last_mu = np.zeros(3)
        self.last_sigma = 0.0

    def add(self, pos_fix: np.ndarray, sd: SingleDiff, dd: dict, t: float) -> str:
        if self.sigma <= 0:
            return ""
        keep = sd.sat[dd["rows_p"]].astype("U1") != "R"
        if int(keep.sum()) < 4:
            return ""
        if "los_p" in dd:   # from dd_system: the rows of the same products (dd_covariance)
            H = dd["los_p"][keep]
            v = dd["dd_p"][keep] - H @ (pos_fix - dd["xlin"])
            R = dd_covariance(sd.var_p, dd["rows_p"][keep], dd["refs_p"][keep])
        else:
            Dp = dd["Dp"][keep]
            H = Dp @ (-sd.los)
            v = Dp @ sd.sd_p - H @ (pos_fix - dd["xlin"])
            R = (Dp * sd.var_p) @ Dp.T
        try:
            L = np.linalg.cholesky(R)
        except np.linalg.LinAlgError:
            return ""
        Hw = np.linalg.solve(L, H)
        vw = np.linalg.solve(L, v)
        dt = 1.0 if self._t is None else max(t - self._t, 1e-3)
        self._t = t
        w = min(1.0, dt / (2.0 * self.tau))
        fade = math.exp(-dt / (20.0 * self.tau))
        self.info = fade * self.info + w * (Hw.T @ Hw)
        self.b = fade * self.b + w * (Hw.T @ vw)
        self.vv = fade * self.vv + w * float(vw @ vw)
        self.dof = fade * self.dof + w * (len(vw) - 3)
        self.samples = fade * self.samples + w
        try:
            mu = np.linalg.solve(self.info, self.b)
        except np.linalg.LinAlgError:
            return ""
        bmu = max(float(self.b @ mu), 0.0)
        factor = max((self.vv - bmu) / self.dof, VAR_FACTOR_MIN) if self.dof > 0 else 1.0
        stat = math.sqrt(bmu / factor)
        self.last_mu, self.last_sigma = mu, stat
        length = float(np.linalg.norm(mu))
        if self.samples >= self.MIN_SAMPLES and stat > self.sigma and length > self.min_m:
            return (f"the code puts the fixed solution {length:.2f} m off ({stat:.1f} sigma "
                    f"over {self.samples:.0f} independent epochs)")
        return ""
