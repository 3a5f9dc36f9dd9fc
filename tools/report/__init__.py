"""Accuracy reports of GNSS solutions against a truth or a reference solution.

Library use::

    from tools.report import make_report, read_pos, truth_ecef
    rep = make_report("rover.pos", truth_ecef([x, y, z]), ref="rtklib.pos", out_dir="rep")
    rep.errors          # pandas DataFrame, one row per epoch (ENU errors [m])
    rep.stats.fix_rate  # SolutionStats dataclass
    rep.summary         # the dict written to summary.json
"""

from tools.report.build import Evaluated, Report, make_report, write_report
from tools.report.posfile import BadLine, PosSolution, STATUS_NAMES, read_pos
from tools.report.stats import BaselineStats, GroupStats, SolutionStats, solution_stats
from tools.report.truth import (Truth, epoch_errors, match_epochs, truth_baseline, truth_ecef, truth_enu,
                                truth_llh, truth_trajectory)

__all__ = ["make_report", "write_report", "Report", "Evaluated", "read_pos", "PosSolution",
           "BadLine", "STATUS_NAMES", "SolutionStats", "GroupStats", "BaselineStats",
           "solution_stats", "Truth", "epoch_errors", "match_epochs", "truth_ecef", "truth_llh",
           "truth_enu", "truth_baseline", "truth_trajectory"]
