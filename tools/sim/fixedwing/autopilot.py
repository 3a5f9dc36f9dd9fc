"""Low-level autopilots of the Rascal 110 (thesis section 7.2, appendix A): the
commands of the landing MPC (acceleration along the path, flight-path angle,
course) turned into throttle, elevator, aileron and rudder.

Longitudinal: a Total Energy Control System (Lambregts [111]). With specific
energy rates in units of g (dimensionless),

    total        E' = gamma + a / g      -> throttle   (thrust changes total energy)
    distribution L' = gamma - a / g      -> pitch      (elevator trades speed for height)

each loop is a PI controller on the error of its rate plus a feed-forward of
its command, so that a commanded climb gets its extra thrust at once and a
commanded acceleration its nose-down pitch at once; a pitch-attitude loop with
pitch-rate damping turns the pitch command into elevator.

Lateral (cascaded, appendix A figure A.1): course error -> course-rate command
-> coordinated-turn bank command -> aileron (PD on bank, P on roll rate), and a
rudder yaw damper / turn coordinator on the yaw-rate excess over the steady
coordinated-turn rate plus sideslip.

Frames and units: ENU course chi (rad, from east towards north, as in
control.fixedwing.model), gamma (rad, up positive), a (m/s^2 along the
flight path), aircraft attitude in the aerospace convention (roll right wing
down +, pitch nose up +), body rates p, q, r (rad/s, FRD). Surface outputs are
the JSBSim normalized commands: throttle [0, 1], elevator / aileron / rudder
[-1, 1] with the JSBSim signs (elevator + = trailing edge down = nose down,
aileron + = roll right, rudder + = nose left).

Pure Python scalar arithmetic (math, not numpy): the autopilot runs at the
120 Hz FDM rate, where numpy's per-call overhead would dominate.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

G = 9.80665


@dataclass(frozen=True)
class AutopilotGains:
    """Gains tuned by hand on the JSBSim Rascal 110 at 25 m/s against the C.1
    responses (benchmarks/fixedwing_id.py identifies the resulting closed loop).
    Why each value:

    - ``tau_a_ref`` / ``tau_gamma_ref`` (s): TECS time constants of the command
      reference model. The loops behind them add ~0.05-0.15 s of lag, so
      0.55 s / 0.7 s give identified closed-loop constants of ~0.6 s / ~0.86 s,
      the C.1 values the MPC model (3.7e-f) assumes.
    - ``k_thr_ff`` throttle per g-unit of commanded energy rate. Measured on
      this model: holding a climb at constant speed costs ~2.2 throttle per
      g-unit, accelerating ~3.4 (drag grows with speed); 1.2 supplies about
      half at once, which avoids the non-minimum-phase kick of a larger jump.
      ``k_thr_p`` 3 / ``k_thr_i`` 10 (per g-unit, per g-unit s) close the loop;
      the integral is high because drag keeps rising during an acceleration
      (with 1.5 the steady acceleration drooped to 0.8 of the command). The
      integrator is the trim throttle.
    - ``k_pitch_ff`` 0.8 rad per rad of gamma command: at 25 m/s the path
      follows pitch within ~0.1 s (alpha lag), so a gamma change needs about
      the same pitch change; 1.0 overshot. ``k_pitch_ff_a`` 0: accelerating at
      constant gamma needs thrust, not nose-down pitch (0.5 lost 0.8 m in a
      3 s, 1 m/s^2 acceleration). ``k_pitch_p`` / ``k_pitch_i`` trim the rest.
    - ``k_theta`` 3 / ``k_q`` 0.3: pitch attitude loop (elevator norm per rad,
      per rad/s), the q term damps the short period.
    - ``k_chi`` 2 1/s course-rate command per rad of course error, and
      ``k_chi_i`` the steady bank straight flight needs (~-0.9 deg here).
    - ``k_phi`` 8 / ``k_p`` 0.2: aileron per rad of bank error / rad/s of roll
      rate. Full aileron gives only ~2 rad/s of roll rate on this model
      (Clda 0.13 vs Clp -0.4): large course steps stay roll-rate and bank
      limited whatever the gain, the stiffer loop speeds up the small ones
      the landing flies; ``k_phi_i`` is the aileron trim (propeller torque).
    - ``k_r`` 4 / ``k_beta`` 2: rudder per rad/s of yaw rate above the
      coordinated-turn rate / per rad of sideslip (yaw damper, coordination).
      With 0.5 / 0.5 the adverse yaw of a roll-in built 2 deg of sideslip whose
      side force held the flight path straight: a 0.05 rad course step first
      moved the wrong way and left 10 % only after 0.6 s, overshooting 33 %
      (the 1.5 / 4 / 0.1 lateral gains); a landing MPC sampling at 0.4 s
      limit-cycled on that lag. Now 10 % after 0.3 s, no wrong-way motion,
      4 % overshoot (measured at 22 m/s; identify_rascal_course refits).
    - limits: bank 35 deg, pitch -15..+20 deg, throttle slew 1.5 /s (JSBSim's
      electric engine misbehaves on a throttle step from rest, and a real ESC
      is slew limited too).
    """

    k_thr_ff: float = 1.2
    k_thr_p: float = 3.0
    k_thr_i: float = 10.0
    k_pitch_ff: float = 0.8
    k_pitch_ff_a: float = 0.0
    k_pitch_p: float = 0.5
    k_pitch_i: float = 1.0
    k_theta: float = 3.0
    k_q: float = 0.3
    k_chi: float = 2.0
    k_chi_i: float = 0.3
    k_phi: float = 8.0
    k_phi_i: float = 1.0
    k_p: float = 0.2
    k_r: float = 4.0
    k_beta: float = 2.0
    phi_max: float = math.radians(35.0)
    theta_min: float = math.radians(-15.0)
    theta_max: float = math.radians(20.0)
    throttle_slew: float = 1.5
    tau_a_ref: float = 0.55
    tau_gamma_ref: float = 0.7


@dataclass
class AirframeState:
    """What the autopilot measures (see module docstring for frames/units)."""

    v: float          # ground speed along the path, m/s
    a: float          # d v / dt, m/s^2
    gamma: float      # flight-path angle, rad
    chi: float        # ENU course, rad
    airspeed: float   # true airspeed, m/s
    roll: float       # rad, right wing down +
    pitch: float      # rad, nose up +
    p: float          # body roll rate, rad/s
    q: float          # body pitch rate, rad/s
    r: float          # body yaw rate, rad/s
    beta: float       # sideslip, rad


@dataclass
class Surfaces:
    """JSBSim normalized commands."""

    throttle: float
    elevator: float
    aileron: float
    rudder: float


def wrap_pi(a: float) -> float:
    """Angle in (-pi, pi]."""
    return a - 2.0 * math.pi * math.floor((a + math.pi) / (2.0 * math.pi))


def _clip(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else hi if x > hi else x


class FwAutopilot:
    """TECS + cascaded lateral autopilot; call :meth:`update` at the FDM rate."""

    def __init__(self, gains: AutopilotGains = AutopilotGains()):
        self.g = gains
        self.reset(0.0, 0.0, 0.0, 0.0)

    def reset(self, throttle_trim: float, pitch_trim: float, elevator_trim: float, throttle_now: float = 0.0,
              aileron_trim: float = 0.0, course_rate_trim: float = 0.0) -> None:
        """Integrators at the trim values (throttle, pitch rad, elevator and aileron
        norm, course-rate bias rad/s);
        ``throttle_now`` is where the slew limiter starts."""
        self.i_thr = throttle_trim
        self.i_pitch = pitch_trim
        self.elev_trim = elevator_trim
        self.i_ail = aileron_trim
        self.i_chi = course_rate_trim
        self.throttle = throttle_now
        self.last_pitch_cmd = pitch_trim
        self.last_phi_cmd = 0.0
        self.a_ref = 0.0
        self.gamma_ref = 0.0
        self.motor_cut = False

    def update(self, s: AirframeState, a_cmd: float, gamma_cmd: float, chi_cmd: float, dt: float,
               freeze_integrators: bool = False) -> Surfaces:
        g = self.g
        # reference model (TECS time constants, as PX4's FW_T_TIME_CONST): the
        # energy loops track first-order filtered commands, which sets the
        # closed-loop lag the MPC model (3.7e-f) assumes and keeps the
        # elevator/throttle from kicking on command steps
        self.a_ref += (a_cmd - self.a_ref) * min(1.0, dt / g.tau_a_ref)
        self.gamma_ref += (gamma_cmd - self.gamma_ref) * min(1.0, dt / g.tau_gamma_ref)
        a_cmd, gamma_cmd = self.a_ref, self.gamma_ref
        # --- TECS (specific energy rates, units of g) ---
        e_cmd_total = gamma_cmd + a_cmd / G
        # pitch feed-forward of the gamma command only: accelerating at constant
        # gamma needs thrust, not a nose-down pitch (that would lose height)
        e_cmd_dist = gamma_cmd - g.k_pitch_ff_a * a_cmd / G
        e_total = (gamma_cmd - s.gamma) + (a_cmd - s.a) / G
        # with the motor cut nothing controls the speed: the pitch loop tracks
        # gamma alone (flight-path priority) instead of diving for speed
        e_dist = (gamma_cmd - s.gamma) - (0.0 if self.motor_cut else (a_cmd - s.a) / G)

        if self.motor_cut:
            # cut is immediate (only a step up from rest upsets JSBSim's motor);
            # the pitch loop alone then holds gamma while the speed decays
            self.throttle = 0.0
        else:
            thr_raw = self.i_thr + g.k_thr_ff * e_cmd_total + g.k_thr_p * e_total
            thr_sat = _clip(thr_raw, 0.0, 1.0)
            step = g.throttle_slew * dt
            self.throttle = _clip(thr_sat, self.throttle - step, self.throttle + step)
            # conditional integration: no wind-up while the throttle is at a
            # limit and the error pushes further into it
            if not freeze_integrators and not ((thr_raw >= 1.0 and e_total > 0) or (thr_raw <= 0.0 and e_total < 0)):
                self.i_thr = _clip(self.i_thr + g.k_thr_i * e_total * dt, 0.0, 1.0)

        pitch_raw = self.i_pitch + g.k_pitch_ff * e_cmd_dist + g.k_pitch_p * e_dist
        pitch_cmd = _clip(pitch_raw, g.theta_min, g.theta_max)
        if not freeze_integrators and pitch_cmd == pitch_raw:
            self.i_pitch = _clip(self.i_pitch + g.k_pitch_i * e_dist * dt, g.theta_min, g.theta_max)
        self.last_pitch_cmd = pitch_cmd
        # elevator + is nose down: a pitch-up error needs negative elevator
        elevator = _clip(self.elev_trim - g.k_theta * (pitch_cmd - s.pitch) + g.k_q * s.q, -1.0, 1.0)

        # --- lateral cascade ---
        e_chi = wrap_pi(chi_cmd - s.chi)
        # ENU course grows anticlockwise (towards north), while a right bank
        # (+roll) turns clockwise: a positive course error needs a left bank
        # the course integrator supplies the small steady bank that straight
        # flight needs against the propeller torque/sideslip (roll ~ -0.9 deg
        # here); near the commanded course only, so course steps do not wind it up
        if not freeze_integrators and abs(e_chi) < 0.1:
            self.i_chi = _clip(self.i_chi + g.k_chi_i * e_chi * dt, -0.1, 0.1)
        chi_dot_cmd = g.k_chi * e_chi + self.i_chi
        v = max(s.v, 1.0)
        phi_cmd = -_clip(math.atan(chi_dot_cmd * v / G), -g.phi_max, g.phi_max)
        self.last_phi_cmd = phi_cmd
        e_phi = phi_cmd - s.roll
        # the integrator is the aileron trim (propeller torque, asymmetries);
        # it integrates only near the commanded bank so turns do not wind it up
        if not freeze_integrators and abs(e_phi) < 0.1:
            self.i_ail = _clip(self.i_ail + g.k_phi_i * e_phi * dt, -0.3, 0.3)
        aileron = _clip(self.i_ail + g.k_phi * e_phi - g.k_p * s.p, -1.0, 1.0)
        # steady coordinated turn yaw rate (FRD r, nose right +) = g/V tan(phi) cos(phi)
        r_turn = G / max(s.airspeed, 1.0) * math.sin(s.roll)
        rudder = _clip(g.k_r * (s.r - r_turn) - g.k_beta * s.beta, -1.0, 1.0)
        return Surfaces(self.throttle, elevator, aileron, rudder)
