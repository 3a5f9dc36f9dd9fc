"""The Rascal 110 in JSBSim as the truth plant of the fixed-wing-on-car landing
(thesis chapter 7): FDM + the autopilots of :mod:`.autopilot`, stepped at its
own rate (120 Hz by default), read out in the project's conventions.

Frames and units (SI throughout):

- ENU local frame: x east, y north, h up (m). Its origin is the geodetic
  point (lat 0, lon 0) at ``DATUM_MSL_M`` above the ellipsoid; at the
  equator the meridians are parallel to north, so the lat/lon grid is the
  tangent plane (to 1e-4 m over the few km of a landing). h is the height
  above the (curved) datum surface, i.e. the height over a road that follows
  the earth, which is what a car deck lies on.
- Ground: JSBSim's terrain is at 0 m MSL, ``DATUM_MSL_M`` = 100 m below the
  ENU datum (h = 0, the road). JSBSim's own gear contact therefore cannot
  occur before the aircraft reaches the car roof (h ~ 1.5 m): the engine
  decides touchdown on the car; :attr:`RascalPlant.on_ground` only reports
  JSBSim's weight-on-wheels, which means the aircraft flew 100 m into the
  ground below the road.
- v ground speed |v_ENU| (m/s, 3-D, as in (3.7)), a = dv/dt (m/s^2),
  gamma = atan2(v_up, |v_horizontal|), chi = atan2(v_north, v_east) (rad,
  from east towards north: the course of control.fixedwing.model).
- Attitude roll/pitch/yaw: FLU body, ZYX Euler angles in ENU (the
  convention of tools.sim.plant / estimation.quaternion): roll = right wing
  down +, pitch = nose DOWN + (so pitch = -theta of the aerospace NED
  convention), yaw = heading from east towards north.
- Wind: ENU vector (m/s) of the air mass motion (blowing towards).

JSBSim is an optional extra: it is imported on first use and a clear
ImportError says how to install it.
"""
from __future__ import annotations

import ctypes
import math
import os
import sys
from dataclasses import dataclass
from pathlib import Path

from tools.sim.fixedwing.autopilot import AirframeState, AutopilotGains, FwAutopilot, wrap_pi

FT = 0.3048
DATUM_MSL_M = 100.0
MODEL = "Rascal110-JSBSim"
ROOT_ENV = "COOPLAND_JSBSIM_ROOT"
# WGS84 radii of curvature at the equator (meridional M, prime vertical N)
_A = 6378137.0
_E2 = 6.69437999014e-3
_R_NORTH = _A * (1.0 - _E2)
_R_EAST = _A


@dataclass
class FwTruth:
    """Truth state of the UAV (ENU frame, SI units; see module docstring)."""

    t: float          # s since reset
    x: float          # east, m
    y: float          # north, m
    h: float          # up, m above the datum (road)
    v: float          # ground speed, m/s
    a: float          # dv/dt, m/s^2
    gamma: float      # flight-path angle, rad
    chi: float        # course, rad (ENU, from east towards north), in (-pi, pi]
    roll: float       # rad, FLU/ENU ZYX
    pitch: float      # rad, FLU/ENU ZYX (nose down +)
    yaw: float        # rad, FLU/ENU ZYX
    airspeed: float   # true airspeed, m/s
    chi_dot: float = 0.0   # coordinated-turn course rate -g tan(roll)/v_h (C.1's x3), rad/s
    vx: float = 0.0   # east velocity, m/s
    vy: float = 0.0   # north velocity, m/s
    vh: float = 0.0   # up velocity, m/s
    throttle: float = 0.0  # normalized command actually applied


def _jsbsim():
    try:
        import jsbsim
    except ImportError as e:  # pragma: no cover - depends on the environment
        raise ImportError("the fixed-wing JSBSim plant needs the jsbsim package: pip install jsbsim "
                          "(or pip install coopland[jsbsim])") from e
    return jsbsim


def resolve_root(root: str | os.PathLike | None = None) -> Path:
    """JSBSim root directory (holding aircraft/Rascal110-JSBSim/ and engine/):
    ``root``, else $COOPLAND_JSBSIM_ROOT, else ../shared/jsbsim from the cwd."""
    if root is None:
        root = os.environ.get(ROOT_ENV) or os.path.join("..", "shared", "jsbsim")
    p = Path(root).resolve()
    xml = p / "aircraft" / MODEL / f"{MODEL}.xml"
    if not xml.is_file():
        raise OSError(f"JSBSim root {p} has no aircraft/{MODEL}/{MODEL}.xml (pass root= or set {ROOT_ENV} to "
                      "the directory holding aircraft/ and engine/)")
    return p


def _libc_fflush() -> None:
    # JSBSim writes through C++ streams synced with C stdio: flush them while
    # fd 1 still points at /dev/null
    try:
        ctypes.CDLL(None).fflush(None)
    except (OSError, AttributeError):
        pass


class _Quiet:
    """Silence JSBSim's C++ stdout chatter (model load messages) at the fd level,
    so CLI and benchmark output stay parseable."""

    def __enter__(self):
        try:
            self.fd = os.dup(1)
        except OSError:
            self.fd = None
            return self
        sys.stdout.flush()
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, 1)
        os.close(devnull)
        return self

    def __exit__(self, *exc):
        if self.fd is not None:
            _libc_fflush()
            os.dup2(self.fd, 1)
            os.close(self.fd)
        return False


# properties read every step (node handles: ~0.05 us per read)
_READ = ("position/lat-geod-rad", "position/long-gc-rad", "position/h-sl-ft",
         "velocities/v-north-fps", "velocities/v-east-fps", "velocities/v-down-fps",
         "accelerations/udot-ft_sec2", "accelerations/vdot-ft_sec2", "accelerations/wdot-ft_sec2",
         "velocities/u-fps", "velocities/v-fps", "velocities/w-fps",
         "attitude/phi-rad", "attitude/theta-rad", "attitude/psi-rad",
         "velocities/p-rad_sec", "velocities/q-rad_sec", "velocities/r-rad_sec",
         "aero/beta-rad")
_WRITE = ("fcs/throttle-cmd-norm", "fcs/elevator-cmd-norm", "fcs/aileron-cmd-norm", "fcs/rudder-cmd-norm")


class RascalPlant:
    """Rascal 110 + autopilot. ``step`` holds the MPC commands for ``dt`` seconds
    and runs autopilot and FDM at ``rate_hz``."""

    TRIM_SETTLE_S = 12.0

    def __init__(self, root: str | None = None, rate_hz: float = 120.0, wind_enu=(0.0, 0.0, 0.0),
                 gains: AutopilotGains = AutopilotGains()):
        if not (10.0 <= rate_hz <= 1000.0):
            raise ValueError(f"rate_hz {rate_hz} outside 10..1000 Hz")
        self.root = resolve_root(root)
        self._js = _jsbsim()
        self.rate_hz = float(rate_hz)
        self.dt_fdm = 1.0 / self.rate_hz
        self.ap = FwAutopilot(gains)
        self.fdm = None
        self.set_wind(wind_enu)
        self.t = 0.0
        self._t_target = 0.0
        self.steps = 0
        self._trim_alpha = math.radians(3.0)
        self._trim_throttle = 0.4

    # ----- FDM plumbing -----
    def _load(self) -> None:
        """A fresh FDM per reset (2 ms): no engine/integrator state leaks between
        Monte Carlo runs, and a run that diverged cannot poison the next."""
        js = self._js
        with _Quiet():
            try:
                js.FGJSBBase().debug_lvl = 0
            except Exception:  # older bindings: only the chatter differs
                pass
            fdm = js.FGFDMExec(str(self.root))
            fdm.set_debug_level(0)
            if not fdm.load_model(MODEL):
                raise OSError(f"JSBSim could not load {MODEL} from {self.root}")
        fdm.set_dt(self.dt_fdm)
        pm = fdm.get_property_manager()
        self.fdm = fdm
        self._r = [pm.get_node(n) for n in _READ]
        self._w = [pm.get_node(n) for n in _WRITE]
        for n, name in zip(self._r + self._w, _READ + _WRITE):
            if n is None:
                raise OSError(f"JSBSim model {MODEL} has no property {name}")
        self._wow = pm.get_node("gear/wow")

    def _apply_wind(self) -> None:
        we, wn, wu = self.wind
        self.fdm["atmosphere/wind-north-fps"] = wn / FT
        self.fdm["atmosphere/wind-east-fps"] = we / FT
        self.fdm["atmosphere/wind-down-fps"] = -wu / FT

    def set_wind(self, wind_enu) -> None:
        """Steady wind (ENU m/s, where the air moves to); takes effect at the next step."""
        w = tuple(float(x) for x in wind_enu)
        if len(w) != 3 or not all(math.isfinite(x) for x in w):
            raise ValueError(f"wind_enu must be 3 finite numbers (m/s), got {wind_enu!r}")
        self.wind = w
        if self.fdm is not None:
            self._apply_wind()

    def _place(self, x: float, y: float, h: float, v: float, chi: float, alpha: float) -> None:
        """Initial condition: ground velocity v along chi (level), wings level,
        nose along the air-relative velocity pitched up by alpha."""
        fdm = self.fdm
        we, wn, wu = self.wind
        ve, vn = v * math.cos(chi), v * math.sin(chi)
        ae, an, au = ve - we, vn - wn, -wu  # air-relative velocity
        psi = math.atan2(ae, an)  # compass heading of the air velocity
        gamma_air = math.atan2(au, math.hypot(ae, an))
        fdm["ic/lat-geod-rad"] = y / _R_NORTH
        fdm["ic/long-gc-rad"] = x / _R_EAST
        fdm["ic/terrain-elevation-ft"] = 0.0
        fdm["ic/h-sl-ft"] = (h + DATUM_MSL_M) / FT
        fdm["ic/phi-rad"] = 0.0
        fdm["ic/theta-rad"] = gamma_air + alpha
        fdm["ic/psi-true-rad"] = psi
        fdm["ic/p-rad_sec"] = fdm["ic/q-rad_sec"] = fdm["ic/r-rad_sec"] = 0.0
        # ground-relative NED velocity set after the attitude: JSBSim keeps it
        fdm["ic/vn-fps"], fdm["ic/ve-fps"], fdm["ic/vd-fps"] = vn / FT, ve / FT, 0.0
        if not fdm.run_ic():
            raise RuntimeError("JSBSim rejected the initial condition")
        # run_ic replaces the atmosphere wind with the IC's (zero) wind
        self._apply_wind()

    def _measure(self) -> tuple[AirframeState, tuple]:
        (lat, lon, hsl, vn, ve, vd, ud, vdd, wd, u, vb, w, phi, th, psi, p, q, r, beta) = (
            n.get_double_value() for n in self._r)
        vn, ve, vd = vn * FT, ve * FT, vd * FT
        vh = math.hypot(vn, ve)
        v = math.sqrt(vh * vh + vd * vd)
        vb2 = math.sqrt(u * u + vb * vb + w * w)
        # |v| is frame independent: dv/dt = v_b . (d v_b/dt)_body / |v_b| (the
        # omega x v term is orthogonal to v), from JSBSim's own derivatives
        a = (u * ud + vb * vdd + w * wd) / vb2 * FT if vb2 > 1e-6 else 0.0
        gamma = math.atan2(-vd, vh)
        chi = math.atan2(vn, ve)
        # true airspeed |v_ground - wind| (no turbulence model is enabled), not
        # vt-fps: JSBSim refreshes that only in the next step after a reset
        we, wn, wu = self.wind
        airspeed = math.sqrt((ve - we) ** 2 + (vn - wn) ** 2 + (-vd - wu) ** 2)
        st = AirframeState(v=v, a=a, gamma=gamma, chi=chi, airspeed=airspeed, roll=phi, pitch=th, p=p, q=q, r=r,
                           beta=beta)
        return st, (lat, lon, hsl, vn, ve, vd, phi, th, psi)

    def _truth(self, st: AirframeState, raw: tuple) -> FwTruth:
        lat, lon, hsl, vn, ve, vd, phi, th, psi = raw
        vals = (st.v, st.a, st.gamma, st.chi, phi, th, psi, st.airspeed, lat, lon, hsl)
        if not all(math.isfinite(z) for z in vals):
            raise FloatingPointError(f"JSBSim state is not finite at t={self.t:.3f} s (diverged)")
        vh = math.hypot(vn, ve)
        # x3 of the C.1 course model: coordinated-turn course rate g tan(phi)/v,
        # negative for a right bank because ENU course grows anticlockwise
        chi_dot = -9.80665 * math.tan(phi) / max(vh, 1.0)
        return FwTruth(t=self.t, x=lon * _R_EAST, y=lat * _R_NORTH, h=hsl * FT - DATUM_MSL_M, v=st.v, a=st.a,
                       gamma=st.gamma, chi=st.chi, roll=phi, pitch=-th, yaw=wrap_pi(math.pi / 2 - psi),
                       airspeed=st.airspeed, chi_dot=chi_dot, vx=ve, vy=vn, vh=-vd, throttle=self.ap.throttle)

    def _run(self, n: int, a_cmd: float, gamma_cmd: float, chi_cmd: float, freeze: bool = False):
        fdm, wr = self.fdm, self._w
        st, raw = self._measure()
        for _ in range(n):
            s = self.ap.update(st, a_cmd, gamma_cmd, chi_cmd, self.dt_fdm, freeze)
            wr[0].set_double_value(s.throttle)
            wr[1].set_double_value(s.elevator)
            wr[2].set_double_value(s.aileron)
            wr[3].set_double_value(s.rudder)
            fdm.run()
            self.t += self.dt_fdm
            self.steps += 1
            st, raw = self._measure()
        return st, raw

    # ----- public API -----
    def reset(self, x: float, y: float, h: float, v: float, chi: float) -> FwTruth:
        """Trimmed, wings-level, level flight at ENU (x, y, h) m with ground speed v
        (m/s) along course chi (rad). Trim is flown, not solved (JSBSim's own trim
        fails on this model's electric engine): the autopilot holds level flight
        at the target ground speed from a rest throttle, then the aircraft is
        placed at the requested point with the settled attitude, controls,
        propeller speed and integrators."""
        for name, val in (("x", x), ("y", y), ("h", h), ("v", v), ("chi", chi)):
            if not math.isfinite(val):
                raise ValueError(f"reset: {name} = {val} is not finite")
        if not (12.0 <= v <= 45.0):
            raise ValueError(f"reset: ground speed {v} m/s outside the Rascal's 12..45 m/s envelope")
        self._load()
        self.t, self.steps = 0.0, 0
        # settle at the requested height (same air density, so the same trim),
        # but at least 30 m above JSBSim's terrain for the settling transient
        self._place(0.0, 0.0, max(h, 30.0 - DATUM_MSL_M), v, chi, self._trim_alpha)
        self.ap.reset(self._trim_throttle, self._trim_alpha, 0.0, throttle_now=0.0)
        n = int(round(self.TRIM_SETTLE_S * self.rate_hz))
        st, raw = self._measure()
        for k in range(n):
            # speed hold through the acceleration command; level, straight
            a_cmd = max(-2.0, min(2.0, 0.8 * (v - st.v)))
            st, raw = self._run(1, a_cmd, 0.0, chi)
        if abs(st.v - v) > 0.5 or abs(st.gamma) > 0.02:
            raise RuntimeError(f"trim did not settle: v {st.v:.2f} m/s (want {v}), gamma {st.gamma:.4f} rad")
        fdm = self.fdm
        alpha, theta = fdm["aero/alpha-rad"], fdm["attitude/theta-rad"]
        thr, elev, ail = self.ap.throttle, fdm["fcs/elevator-cmd-norm"], self.ap.i_ail
        chi_i = self.ap.i_chi
        self._trim_alpha, self._trim_throttle = alpha, thr
        self._place(x, y, h, v, chi, alpha)
        # integrators carry the trim: the throttle, and the pitch with the
        # elevator that holds it at zero attitude error
        self.ap.reset(thr, theta, elev, throttle_now=thr, aileron_trim=ail,
                      course_rate_trim=chi_i)
        self.t, self.steps, self._t_target = 0.0, 0, 0.0
        return self._truth(*self._measure())

    def step(self, a_cmd: float, gamma_cmd: float, chi_cmd: float, dt: float) -> FwTruth:
        """Hold the commands (a m/s^2 along the path, gamma rad, ENU course rad)
        for dt seconds. The FDM runs whole steps of 1/rate_hz: a dt shorter than
        one step may run none (the returned t says where the plant is); over
        many calls the plant time follows the sum of dt to half a step."""
        if self.fdm is None:
            raise RuntimeError("RascalPlant.step before reset")
        for name, val in (("a_cmd", a_cmd), ("gamma_cmd", gamma_cmd), ("chi_cmd", chi_cmd), ("dt", dt)):
            if not math.isfinite(val):
                raise ValueError(f"step: {name} = {val} is not finite")
        if dt <= 0:
            raise ValueError(f"step: dt = {dt} s must be positive")
        # whole FDM steps that keep the plant clock on the caller's clock: the
        # fraction left over is carried to the next call, not lost
        self._t_target += dt
        n = int(round((self._t_target - self.t) * self.rate_hz))
        return self._truth(*self._run(max(n, 0), a_cmd, gamma_cmd, chi_cmd))

    def set_motor_cut(self, cut: bool = True) -> None:
        """Motor off (throttle 0 at once) until the next reset or set_motor_cut(False):
        for the final flare onto the roof. The autopilot keeps the flight-path
        command with the elevator, the speed decays."""
        self.ap.motor_cut = bool(cut)

    def truth(self) -> FwTruth:
        if self.fdm is None:
            raise RuntimeError("RascalPlant.truth before reset")
        return self._truth(*self._measure())

    @property
    def on_ground(self) -> bool:
        """JSBSim weight-on-wheels (its terrain is 100 m below the road datum)."""
        return self.fdm is not None and bool(self._wow.get_double_value())
