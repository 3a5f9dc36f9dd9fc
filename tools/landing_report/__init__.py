"""The landing page: one self-contained HTML file of a landing or a Monte Carlo of landings
(summary tables, abort reasons, distributions, worst runs with the commands repeating them,
world-frame and relative maps, side view over the danger zone, time series and a replay),
drawn from typed records any runner fills (tools.landing_report.trace).

Library use::

    from tools.landing_report import LandingSection, LandingTrace, RunOutcome, Scene, write_landing_page
    write_landing_page("out/index.html", scene, [LandingSection("mpc", summary, outcomes, traces)])

The page modules import matplotlib; this package's __init__ imports only the records.
"""
from tools.landing_report.trace import (WARMUP_MODE, LandingSection, LandingTrace, RunOutcome, Scene, Touchdown,
                                        TraceEvent)

__all__ = ["LandingSection", "LandingTrace", "RunOutcome", "Scene", "Touchdown", "TraceEvent", "WARMUP_MODE",
           "write_landing_page", "landing_page"]


def __getattr__(name):  # the page builder (matplotlib) only when asked for
    if name in ("write_landing_page", "landing_page"):
        from tools.landing_report import page
        return getattr(page, name)
    raise AttributeError(name)
