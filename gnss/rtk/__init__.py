"""RTK and moving-baseline relative positioning: double-differenced phase and code in an EKF
over the baseline and single-difference ambiguities, LAMBDA integer resolution
(:mod:`gnss.ambiguity`), continuous / instantaneous / fix-and-hold AR (thesis 8.1.4).

Entry points: :class:`RtkSolver` (incremental: one rover epoch in, one Solution out) and
:func:`post_process` (two logs in, a list of Solutions out); :class:`RtkOptions` /
:func:`load_options` (TOML). GLONASS ambiguities are fixed once their inter-channel biases
are known to cancel or calibrated (:mod:`gnss.rtk.glonass`).
"""

from gnss.rtk.glonass import GlonassAr
from gnss.rtk.options import AR_MODES, GLONASS_AR_MODES, MODES, RtkOptions, load_options
from gnss.rtk.post import match_base, merged_nav, post_process
from gnss.rtk.solver import RtkSolver

__all__ = ["AR_MODES", "GLONASS_AR_MODES", "GlonassAr", "MODES", "RtkOptions", "RtkSolver",
           "load_options", "match_base", "merged_nav", "post_process"]
