"""The world-frame record of one simulated landing, kept in RunResult.trace beside the
controller-rate arrays, for the landing page (tools.landing_report): both vehicles'
positions from t = 0 (the estimator warm-up included, when the supervisor is not yet
engaged), the supervisor's events and the positions at touchdown.

Trace keys added (time base: that of the engine's ``trace["t"]``):

* ``track_t`` (n,) s; ``drone_enu``, ``platform_enu`` (n, 3) world ENU m (the drone's
  antenna/centre of mass and the landing platform's deck or roof centre; z up, the quad-boat
  from the mean deck level, the fixed-wing from the road); ``platform_course`` (n,) rad (ENU,
  from east towards north); ``rel_vz`` (n,) m/s, drone minus platform vertical speed;
* ``event_t`` (k,) s, ``event_kind``, ``event_mode``, ``event_text`` (k,) str: the
  supervisor's events (control.supervision.Event);
* ``td_drone_enu``, ``td_platform_enu`` (3,) m at touchdown (empty arrays without one).

Appending a few floats per sample costs about 2 us (the controller step it sits beside
takes milliseconds); lists, not preallocated arrays, since a run's length is not known.
"""
from __future__ import annotations

import numpy as np

TRACK_KEYS = ("track_t", "drone_enu", "platform_enu", "platform_course", "rel_vz")


class Track:
    """Collects the samples; ``into(trace, ...)`` adds them to a trace dict as arrays."""

    def __init__(self):
        self.rows: list[tuple] = []

    def add(self, t: float, drone_e: float, drone_n: float, drone_u: float, plat_e: float, plat_n: float,
            plat_u: float, course: float, rel_vz: float) -> None:
        self.rows.append((t, drone_e, drone_n, drone_u, plat_e, plat_n, plat_u, course, rel_vz))

    def into(self, trace: dict, events=(), t_offset: float = 0.0, td_drone=None, td_platform=None) -> dict:
        """trace updated with the track, the events (their times minus t_offset, s) and the
        touchdown positions (m, None: no touchdown); returns trace."""
        a = np.array(self.rows, float).reshape(-1, 9)
        trace.update(track_t=a[:, 0], drone_enu=a[:, 1:4], platform_enu=a[:, 4:7], platform_course=a[:, 7],
                     rel_vz=a[:, 8])
        ev = list(events)
        trace.update(event_t=np.array([e.t - t_offset for e in ev], float),
                     event_kind=np.array([e.kind for e in ev], str), event_mode=np.array([e.mode for e in ev], str),
                     event_text=np.array([e.reason for e in ev], str))
        trace["td_drone_enu"] = np.asarray(td_drone if td_drone is not None else [], float)
        trace["td_platform_enu"] = np.asarray(td_platform if td_platform is not None else [], float)
        return trace
