"""Receiver velocity and clock drift from Doppler by weighted least squares: range rate with
the Sagnac rate term and the flight-time rate correction."""

from __future__ import annotations

import numpy as np

from gnss.models.orbit import OMGE_WGS84, SatStates
from gnss.obs import CLIGHT
from gnss.spp.pseudorange import CodeMeasurements

DOPPLER_SIGMA_MPS = 0.1


def doppler_velocity(x: np.ndarray, st: SatStates, meas: CodeMeasurements, ok: np.ndarray,
                     el: np.ndarray, sigma_mps: float = DOPPLER_SIGMA_MPS):
    """Velocity (3,) ECEF [m/s], its covariance (3,3) [m^2/s^2] and c * clock drift [m/s] at
    receiver position ``x`` (ECEF m) from the primary-signal Doppler [Hz] of the satellites
    ``ok`` (elevations ``el`` [rad] of those). One outlier pass drops residuals above
    max(1 m/s, 5 x RMS). None when fewer than 4 Dopplers are usable."""
    idx = np.flatnonzero(ok)
    dop = meas.dop[idx]
    good = np.isfinite(dop) & np.all(np.isfinite(st.vel[idx]), axis=1) & np.isfinite(
        st.drift[idx])
    if good.sum() < 4:
        return None
    idx, el, dop = idx[good], el[good], dop[good]
    rs, vs = st.pos[idx], st.vel[idx]
    rr = -meas.lam[idx] * dop  # range rate [m/s]; RINEX Doppler is positive when approaching
    d = rs - x
    e = d / np.linalg.norm(d, axis=1)[:, None]
    var = (sigma_mps / np.maximum(np.sin(el), 0.1)) ** 2
    keep = np.ones(len(idx), bool)
    vr = np.zeros(3)
    drift = 0.0
    q = None
    for it in range(4):
        # The satellite moves during the flight time, which itself changes at the range rate:
        # d rho/dt = (e.vs - e.vr) / (1 + e.vs/c) (a ~1 cm/s effect RTKLIB neglects).
        esv = np.einsum("ij,ij->i", vs, e)
        rate = ((esv - e @ vr) / (1.0 + esv / CLIGHT)
                # time derivative of the Sagnac term omega_e (xs yr - ys xr) / c
                + OMGE_WGS84 / CLIGHT * (vs[:, 0] * x[1] + rs[:, 0] * vr[1]
                                         - vs[:, 1] * x[0] - rs[:, 1] * vr[0]))
        v = rr - (rate + drift - CLIGHT * st.drift[idx])
        h = np.hstack([-e, np.ones((len(idx), 1))])
        if it == 2:  # one outlier pass once the solution is close
            rms = np.sqrt(np.mean(v[keep] ** 2))
            keep &= np.abs(v) <= max(1.0, 5.0 * rms)
            if keep.sum() < 4:
                return None
        w = keep / var
        n = h.T @ (h * w[:, None])
        try:
            q = np.linalg.inv(n)
        except np.linalg.LinAlgError:
            return None
        dx = q @ (h.T @ (w * v))
        vr = vr + dx[:3]
        drift += dx[3]
    return vr, q[:3, :3], float(drift)
