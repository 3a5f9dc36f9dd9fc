"""The records the landing page is drawn from: the seam between whoever flew a landing (the
simulator today, ``coopland fly`` from its flight log later) and the page builder
(tools.landing_report.page).

A landing is one :class:`LandingTrace` (samples over time) and one :class:`RunOutcome` (its
scalar result, one row of the tables and distributions). A page is a list of
:class:`LandingSection`, one per controller (or per flight): its summary object, the outcomes
of all its runs and the traces of those that were recorded.

Frames and units throughout: world ENU metres with a local origin (east x, north y, up z),
velocities m/s, angles rad (courses ENU, from east towards north), times in seconds since the
supervisor took over, the *landing start* (negative times: the warm-up before it, when only the
estimators run). Relative quantities are drone minus platform; heights are above the deck
(quad on a boat) or the roof (fixed-wing on a car).

Filling a trace from a flight log (tools.fly writes one JSON ``step`` line per controller
sample, ``event`` lines and an ``end`` line): ``t`` = the step's ``t`` minus the time the
supervisor was engaged (the runtime's ``t_engaged``; samples before it are the warm-up, mode
"warmup"); ``drone_enu``/``platform_enu`` = the step's ``inputs.vehicle_pos`` and
``inputs.platform_pos`` (lat, lon, alt) converted to ENU about the ``meta`` record's frame origin;
``rel`` = those positions' difference with the height above the deck, or the estimate (``est.rel``)
where a position is missing; ``truth`` = True only when the step's ``truth`` block (SITL) was used
instead; ``est_rel``/``rel_sigma`` = ``est.rel[:2]``/``est.sigma``; ``mode`` = the step's ``mode``;
``solver_ms`` = ``wall_ms``; ``command`` = ``cmd`` (phi, theta, psidot, vz) with command_names;
``gnss`` = ``inputs.gps``; ``events`` = the ``event`` lines (kind = their ``what``); ``touchdown``
from the contact or touchdown event and the positions at it (None without one). The summary a
flight's LandingSection carries uses the keys of tools.sim.montecarlo.summarize where it knows
them (runs 1, landed, aborts, retries, touchdown_vz_min_mps, solver_ms_p50/p99, ...) and the
flight's own (tools.landing_report.tables.FLIGHT_KEYS: result, reason, overruns, refusals, drag
fit, ...); a key it does not know shows as a dash; the abort table counts the RunOutcome's
abort_reasons. The Scene of a quadcopter flight: tools.sim.report.quad_scene(name, title=...)
with flight=True and no warm-up (tools.fly.page_records and tools.fly.report fill all this). Arrays a source does not have stay None (NaN-filled by
:meth:`LandingTrace.checked`) and the page leaves out what depends on them.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

WARMUP_MODE = "warmup"  # mode of the samples before the supervisor takes over


@dataclass(frozen=True)
class TraceEvent:
    """One supervisor or runtime event. kind: "mode" (a transition, mode = the new mode: an abort
    is a transition to "abort", a retry one from "hold" back to "align"), "climb", "pause",
    "replay", "refused", "wait", a failsafe name of the flight runtime, ...; text: why."""

    t: float
    kind: str
    mode: str
    text: str


@dataclass(frozen=True, eq=False)   # arrays: compared by identity
class Touchdown:
    """Where and how the drone met the platform. t: s since the landing start; drone_enu,
    platform_enu: (3,) world ENU m at that moment; rel_vz: drone minus platform vertical speed
    (m/s, negative = sinking onto the deck); err_m: horizontal distance from the platform's
    centre (m); landed: inside the landing area and meeting the supervisor's rules (False: a
    crash or a contact during a go-around)."""

    t: float
    drone_enu: np.ndarray
    platform_enu: np.ndarray
    rel_vz: float
    err_m: float
    landed: bool = True


@dataclass(eq=False)   # arrays: compared by identity
class LandingTrace:
    """One landing, sampled at the controller rate (or faster); n samples, all arrays of length n.

    t: (n,) s since the landing start (< 0: warm-up);
    drone_enu, platform_enu: (n, 3) world ENU m (drone: centre of mass / antenna; platform: its deck
        or roof centre, the touchdown point);
    platform_course: (n,) rad, the platform's course over ground (draws the boat or car heading);
    rel: (n, 3) drone minus platform: dx, dy (m, ENU) and height above the deck or roof (m);
    rel_vz: (n,) m/s, vertical speed relative to the deck;
    est_rel: (n, 2) the relative dx, dy the controller flew on (m; NaN where none);
    rel_sigma: (n,) m, its 1-sigma horizontal uncertainty;
    mode: (n,) str, the supervisor's mode at each sample ("warmup" before it took over);
    horizon: (n,) the controller's horizon N (samples; NaN: none); solver_ms: (n,) ms per
        controller step (NaN: no step);
    command: (n, k) the commands sent, named (with units) by command_names;
    gnss: (n,) str, relative-position quality ("fix", "float", ...; "" unknown);
    events: the supervisor's events; touchdown: None if the drone never met the platform;
    label: how the page names this landing ("mpc run 12", "flight 2026-05-01 10:22");
    truth: True when positions are truth (simulation), False when they are the vehicles' own
        estimates (a flight log); repeat: the command that repeats this landing ("" none).
    """

    t: np.ndarray
    drone_enu: np.ndarray
    platform_enu: np.ndarray
    rel: np.ndarray
    platform_course: np.ndarray | None = None
    rel_vz: np.ndarray | None = None
    est_rel: np.ndarray | None = None
    rel_sigma: np.ndarray | None = None
    mode: np.ndarray | None = None
    horizon: np.ndarray | None = None
    solver_ms: np.ndarray | None = None
    command: np.ndarray | None = None
    command_names: tuple = ()
    gnss: np.ndarray | None = None
    events: list = field(default_factory=list)
    touchdown: Touchdown | None = None
    label: str = ""
    truth: bool = True
    repeat: str = ""

    def checked(self) -> "LandingTrace":
        """Self with every array as float (str for mode, gnss) and of length n, the optional
        ones filled (NaN, "" or the course from the platform's track); ValueError naming the
        field whose shape is wrong. The page calls it on every trace it draws."""
        t = np.asarray(self.t, float).reshape(-1)
        n = t.size
        if n < 2:
            raise ValueError(f"LandingTrace {self.label!r}: needs at least 2 samples, got {n}")
        if np.any(np.diff(t) < 0) or not np.all(np.isfinite(t)):
            raise ValueError(f"LandingTrace {self.label!r}: t must be finite and non-decreasing")

        def arr(name, cols=None, fill=np.nan):
            v = getattr(self, name)
            shape = (n,) if cols is None else (n, cols)
            if v is None or np.size(v) == 0:
                return np.full(shape, fill, float)
            a = np.asarray(v, float)
            if a.shape != shape:
                raise ValueError(f"LandingTrace {self.label!r}: {name} has shape {a.shape}, expected {shape}")
            return a

        def text(name, fill):
            v = getattr(self, name)
            if v is None or np.size(v) == 0:
                return np.full(n, fill, dtype=object).astype(str)
            a = np.asarray(v).astype(str)
            if a.shape != (n,):
                raise ValueError(f"LandingTrace {self.label!r}: {name} has shape {a.shape}, expected ({n},)")
            return a

        drone, plat = arr("drone_enu", 3), arr("platform_enu", 3)
        course = arr("platform_course")
        if not np.isfinite(course).any():  # from the platform's own track
            v = np.gradient(plat[:, :2], t, axis=0) if n > 1 and np.ptp(t) > 0 else np.zeros((n, 2))
            course = np.arctan2(v[:, 1], v[:, 0])
        cmd = None if self.command is None or np.size(self.command) == 0 else np.asarray(self.command, float)
        if cmd is not None and (cmd.ndim != 2 or cmd.shape[0] != n or cmd.shape[1] != len(self.command_names)):
            raise ValueError(f"LandingTrace {self.label!r}: command has shape {cmd.shape}, expected "
                             f"({n}, {len(self.command_names)}) for command_names {self.command_names}")
        return LandingTrace(t=t, drone_enu=drone, platform_enu=plat, rel=arr("rel", 3), platform_course=course,
                            rel_vz=arr("rel_vz"), est_rel=arr("est_rel", 2), rel_sigma=arr("rel_sigma"),
                            mode=text("mode", ""), horizon=arr("horizon"), solver_ms=arr("solver_ms"),
                            command=cmd, command_names=tuple(self.command_names) if cmd is not None else (),
                            gnss=text("gnss", ""), events=list(self.events), touchdown=self.touchdown,
                            label=self.label, truth=self.truth, repeat=self.repeat)

    @property
    def landing_started(self) -> np.ndarray:
        """(n,) bool: samples after the warm-up (t >= 0)."""
        return np.asarray(self.t) >= 0.0


@dataclass(frozen=True)
class RunOutcome:
    """One landing's result (a row of the worst-runs table, a point of the distributions).
    k: run index in its Monte Carlo (None: a single landing); seed: the run's own seed;
    start: (dx, dy, h) m at the start; touchdown_*: None without a landing (t s since the
    landing start, vz m/s relative, err m horizontal); min_margin_m: least height above the
    danger zone's bound (m, negative inside it); violation_m: deepest entry into it (m, <= 0:
    never entered); crashed: touched the platform outside its landing area; repeat: the
    command that repeats this run alone ("" none)."""

    k: int | None
    seed: int | None
    start: tuple
    landed: bool
    attempts: int
    aborts: int
    touchdown_t: float | None
    touchdown_vz: float | None
    touchdown_err: float | None
    min_margin_m: float | None
    violation_m: float | None
    crashed: bool = False
    abort_reasons: tuple = ()
    repeat: str = ""


@dataclass
class LandingSection:
    """One controller's (or one flight's) part of the page.

    name: controller name ("mpc") or flight label; summary: its summary.json object
    (tools.sim.montecarlo.summarize keys; a missing key shows as a dash); outcomes: every run,
    in run order; traces: the recorded ones (the page draws up to its MAX_TRACES of them);
    notes: lines printed under the heading."""

    name: str
    summary: dict
    outcomes: list
    traces: list
    notes: list = field(default_factory=list)


@dataclass(frozen=True)
class Scene:
    """What the page needs to know about the vehicles and the rules they were judged by.

    title: the page heading; kind: "quad-boat" or "fixedwing-car" (picks the summary rows);
    drone, platform: how the page names the vehicles ("drone"/"boat", "UAV"/"car");
    zone: the danger zone (control.mpc.safety.SafetyZone: ds, hs, dl m) drawn in the side view
    and around the deck; vz_min (m/s), err_max (m): the touchdown requirements (relative
    vertical speed at least vz_min, horizontal error at most err_max); side_axis: the side
    view's abscissa, "radius" (the zone's radius max(|dx|, |dy|), approaches from any side) or
    "dx" (signed along-track offset, approaches from behind); flight: the page of a real flight
    (a flight log: positions and touchdown are the vehicles' own estimates, the summary rows a
    flight's, tools.landing_report.tables.FLIGHT_KEYS); warmup_s: the warm-up before the
    landing start (s, 0: none); warmup_note: why the start differs from the first controller
    sample (shown with the figures); notes: lines under the heading; repeat_hint: how to
    repeat a run (the worst-runs table's caption)."""

    title: str
    kind: str
    zone: object
    vz_min: float
    err_max: float
    drone: str = "drone"
    platform: str = "boat"
    side_axis: str = "radius"
    flight: bool = False
    warmup_s: float = 0.0
    warmup_note: str = ""
    notes: tuple = ()
    repeat_hint: str = ""

    @property
    def deck(self) -> str:
        """What the drone lands on: "deck" (a boat) or "roof" (a car)."""
        return "roof" if self.kind == "fixedwing-car" else "deck"
