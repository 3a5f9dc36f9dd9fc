"""Accuracy statistics of per-epoch errors (the DataFrame of :func:`truth.epoch_errors`).

Definitions (so that numbers can be checked by hand):

* ``std`` is the population standard deviation (ddof = 0), so rms^2 = mean^2 + std^2 per axis;
* CEP50/CEP95 are empirical percentiles (numpy's linear interpolation) of the horizontal
  (sqrt(e^2 + n^2)) or 3-D error magnitudes - no distribution is assumed;
* fix rate = fixed epochs / evaluated epochs; wrong-fix rate = fixed epochs with 3-D error above
  the threshold / fixed epochs; without truth but with a known baseline length, fixed epochs
  whose |length error| is above the threshold (a wrong fix of a moving baseline shows in its
  length); undefined otherwise;
* time to first fix = time of the first fixed epoch - time of the first evaluated epoch [s];
* a fix loss is a fixed epoch followed by a non-fixed epoch or by a gap (a time step above 1.5
  nominal intervals, the nominal interval being the median step).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np
import pandas as pd

from tools.report.posfile import STATUS_NAMES


@dataclass
class GroupStats:
    """Error statistics of one group of epochs (one status, or all). Metres, ENU of the truth."""

    epochs: int
    fraction: float
    mean_enu_m: list[float]
    rms_enu_m: list[float]
    std_enu_m: list[float]
    rms_h_m: float
    rms_3d_m: float
    cep50_h_m: float
    cep95_h_m: float
    cep50_3d_m: float
    cep95_3d_m: float
    max_h_m: float
    max_3d_m: float


@dataclass
class BaselineStats:
    """Baseline length error (measured - expected) [m] over fixed epochs (all epochs if none is
    fixed); ``epochs_used`` says which."""

    expected_length_m: float | None
    mean_length_m: float
    mean_error_m: float | None
    rms_error_m: float | None
    std_error_m: float | None
    max_abs_error_m: float | None
    epochs_used: str


@dataclass
class SolutionStats:
    """Everything the report says about one solution against one truth."""

    epochs: int
    fix_epochs: int
    fix_rate: float
    wrong_fixes: int | None
    wrong_fix_rate: float | None
    wrong_fix_basis: str | None     # "3-D error", "baseline length error" or None
    threshold_m: float
    ttff_s: float | None
    first_fix_epoch: int | None     # 1-based index among evaluated epochs
    fix_losses: int
    gaps: int
    missing_epochs: int
    interval_s: float | None
    overall: GroupStats
    by_status: dict[str, GroupStats] = field(default_factory=dict)
    baseline: BaselineStats | None = None

    def to_dict(self) -> dict:
        return asdict(self)


def group_stats(df: pd.DataFrame, total: int) -> GroupStats:
    """Statistics of the rows of ``df`` (at least one); ``total`` gives the fraction."""
    enu = df[["e_m", "n_m", "u_m"]].to_numpy()
    h = df["h_m"].to_numpy()
    d3 = df["d3_m"].to_numpy()
    return GroupStats(
        epochs=len(df), fraction=len(df) / total if total else 0.0,
        mean_enu_m=enu.mean(axis=0).tolist(), rms_enu_m=np.sqrt((enu ** 2).mean(axis=0)).tolist(),
        std_enu_m=enu.std(axis=0).tolist(),
        rms_h_m=float(np.sqrt((h ** 2).mean())), rms_3d_m=float(np.sqrt((d3 ** 2).mean())),
        cep50_h_m=float(np.percentile(h, 50)), cep95_h_m=float(np.percentile(h, 95)),
        cep50_3d_m=float(np.percentile(d3, 50)), cep95_3d_m=float(np.percentile(d3, 95)),
        max_h_m=float(h.max()), max_3d_m=float(d3.max()))


def _baseline_stats(df: pd.DataFrame, fixed: np.ndarray) -> BaselineStats | None:
    if "length_m" not in df:
        return None
    use = fixed if fixed.any() else np.ones(len(df), dtype=bool)
    length = df["length_m"].to_numpy()[use]
    if "length_err_m" in df:
        err = df["length_err_m"].to_numpy()[use]
        expected = float(np.mean(length - err))
        m, r, s, mx = (float(err.mean()), float(np.sqrt((err ** 2).mean())), float(err.std()),
                       float(np.abs(err).max()))
    else:
        expected = m = r = s = mx = None
    return BaselineStats(expected, float(length.mean()), m, r, s, mx,
                         "fixed" if fixed.any() else "all (none fixed)")


def solution_stats(df: pd.DataFrame, threshold_m: float = 0.10, has_truth: bool = True) -> SolutionStats:
    """Statistics of per-epoch errors ``df``; wrong fixes from the 3-D error when ``has_truth``,
    else from the baseline length error when that is known."""
    if len(df) == 0:
        raise ValueError("no epochs to evaluate")
    t = df["t_gpst_s"].to_numpy()
    q = df["status"].to_numpy()
    d3 = df["d3_m"].to_numpy()
    fixed = q == 1
    n = len(df)
    nfix = int(fixed.sum())
    steps = np.diff(t)
    interval = float(np.median(steps)) if len(steps) else None
    gap_after = np.zeros(n, dtype=bool)
    missing = 0
    if interval and interval > 0:
        big = steps > 1.5 * interval
        gap_after[:-1] = big
        missing = int(np.sum(np.round(steps[big] / interval) - 1))
    losses = int(np.sum(fixed[:-1] & (~fixed[1:] | gap_after[:-1]))) if n > 1 else 0
    first = int(np.argmax(fixed)) if nfix else None
    if has_truth:
        basis, wrong = "3-D error", int(np.sum(fixed & (d3 > threshold_m)))
    elif "length_err_m" in df:
        basis = "baseline length error"
        wrong = int(np.sum(fixed & (np.abs(df["length_err_m"].to_numpy()) > threshold_m)))
    else:
        basis, wrong = None, None
    by_status = {STATUS_NAMES[s]: group_stats(df[q == s], n) for s in sorted(set(q.tolist()))}
    return SolutionStats(
        epochs=n, fix_epochs=nfix, fix_rate=nfix / n,
        wrong_fixes=wrong, wrong_fix_rate=(wrong / nfix if nfix and wrong is not None else None),
        wrong_fix_basis=basis if nfix else None, threshold_m=threshold_m,
        ttff_s=float(t[first] - t[0]) if first is not None else None,
        first_fix_epoch=first + 1 if first is not None else None,
        fix_losses=losses, gaps=int(gap_after.sum()), missing_epochs=missing, interval_s=interval,
        overall=group_stats(df, n), by_status=by_status, baseline=_baseline_stats(df, fixed))


def headline(st: SolutionStats) -> dict:
    """The stable summary keys of the issue: rms_enu_m of fixed epochs; cep95_h_m and max_3d_m
    over all evaluated epochs; baseline_length_error_m = mean over fixed epochs."""
    fix = st.by_status.get("fix")
    return {
        "epochs": st.epochs,
        "fix_rate": st.fix_rate,
        "wrong_fix_rate": st.wrong_fix_rate,
        "ttff_s": st.ttff_s,
        "rms_enu_m": fix.rms_enu_m if fix else None,
        "cep95_h_m": st.overall.cep95_h_m,
        "max_3d_m": st.overall.max_3d_m,
        "baseline_length_error_m": st.baseline.mean_error_m if st.baseline else None,
    }
