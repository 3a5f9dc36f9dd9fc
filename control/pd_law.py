"""The hybrid PD landing law of thesis section 3.1 shared by both vehicles' PD controllers
(control.quadboat.pd, control.fixedwing.pd): pole-placement gain design, the flare law (3.2)
and the Fig 3.2 zone automaton with abort and retry."""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import Enum

import numpy as np
from scipy.linalg import expm
from scipy.optimize import brentq

from control.mpc.safety import SafetyZone

ZETA = 1.0 / math.sqrt(2.0)  # design damping of every loop
SEPARATION = 5.0             # outer loop natural frequency = inner loop's / SEPARATION (cascade rule)
REPLAY_SAMPLES = 6           # length of the "plan" a PD hands the supervisor: its command held (ZOH)


# ------------------------------------------------------------------ gain design
def pd_second_order(omega: float, zeta: float = ZETA) -> tuple[float, float]:
    """(kp, kd) putting a double integrator's poles at s^2 + 2 zeta omega s + omega^2."""
    if not (omega > 0 and zeta > 0):
        raise ValueError(f"pd_second_order needs omega > 0 and zeta > 0, got {omega}, {zeta}")
    return omega**2, 2.0 * zeta * omega


def first_order_loop_gain(tau: float, zeta: float = ZETA) -> float:
    """Gain k of a P loop around an integrator behind a first-order lag tau:
    tau s^2 + s + k = 0 has damping zeta for k = 1 / (4 zeta^2 tau)."""
    if not (tau > 0 and zeta > 0):
        raise ValueError(f"first_order_loop_gain needs tau > 0 and zeta > 0, got {tau}, {zeta}")
    return 1.0 / (4.0 * zeta**2 * tau)


@dataclass(frozen=True)
class FlareLaw:
    """Flare law (3.2) on a vertical rate (m/s, up, negative = sinking): rate0 above
    h_f, h' = -(h + hb)/T below; h in m above the landing surface."""

    T: float
    hb: float
    rate0: float

    def __post_init__(self):
        if not (self.T > 0 and self.hb > 0 and self.rate0 < 0):
            raise ValueError(f"FlareLaw needs T > 0, hb > 0, rate0 < 0; got {self}")

    @property
    def h_flare(self) -> float:
        """Switching height -(T rate0 + hb) of (3.2), where both branches give rate0."""
        return -self.T * self.rate0 - self.hb

    @property
    def touchdown_rate(self) -> float:
        return -self.hb / self.T

    def rate(self, h):
        h = np.asarray(h, float)
        return np.where(h >= self.h_flare, self.rate0, -(h + self.hb) / self.T)


def flare_design(tau: float, rate0: float, td_rate: float, zeta: float = 1.0) -> FlareLaw:
    """Flare law (3.2) for a first-order rate response with time constant tau (s).

    Below h_f the flare is a P loop on e = h + hb with gain 1/T around the lagging rate:
    tau T e'' + T e' + e = 0, damping sqrt(T / tau) / 2, so T = 4 zeta^2 tau (zeta 1: the
    flare never overshoots). The flare starts at e = -T rate0 with rate rate0 whatever hb
    is, so the touchdown rate is the rate on that trajectory where e falls to hb: hb is read
    off the closed-form response where the *achieved* rate equals td_rate (m/s, < 0)."""
    if not (tau > 0 and zeta > 0 and td_rate < 0 and rate0 < td_rate):
        raise ValueError(f"flare_design needs tau > 0, zeta > 0, rate0 < td_rate < 0; got {tau}, {zeta}, "
                         f"{rate0}, {td_rate}")
    T = 4.0 * zeta**2 * tau
    A = np.array([[0.0, 1.0], [-1.0 / (tau * T), -1.0 / tau]])
    x0 = np.array([-T * rate0, rate0])
    ts = np.linspace(0.0, 20.0 * T, 2001)
    Ad = expm(A * (ts[1] - ts[0]))
    xs = [x0]
    for _ in ts[1:]:
        xs.append(Ad @ xs[-1])
    rates = np.array(xs)[:, 1]
    k = int(np.argmax(rates >= td_rate))
    if k == 0:
        raise ValueError(f"flare_design: the rate never reaches {td_rate} m/s")
    t_td = brentq(lambda t: (expm(A * t) @ x0)[1] - td_rate, ts[k - 1], ts[k])
    hb = float((expm(A * t_td) @ x0)[0])
    if not hb > 0:
        raise ValueError(f"flare_design: damping {zeta} overshoots (e = {hb:.3f} m at rate {td_rate} m/s); "
                         "use zeta >= 1")
    return FlareLaw(T=T, hb=hb, rate0=rate0)


# ------------------------------------------------------------------ Fig 3.2 automaton
class PDMode(str, Enum):
    HOLD = "hold"          # alignment: hold the safe altitude until close
    DESCEND = "descend"    # inside the descent area: flare law
    ABORT = "abort"        # dangerous state: go to the safe altitude
    SAFE_HOLD = "safe_hold"  # hold the safe altitude, then retry
    LANDED = "landed"
    FAILED = "failed"      # retries used up: hold the safe altitude


@dataclass
class HybridConfig:
    """danger_tol (m): depth inside the zone that triggers the abort (the supervisor's
    default); safe_altitude (m above the deck); rearm_s: hold time before a retry."""

    danger_tol: float = 0.1
    safe_altitude: float = 5.0
    rearm_s: float = 1.0
    max_retries: int = 2
    h_cut: float = 0.05


@dataclass
class HybridLogic:
    """The zone automaton of Fig 3.2: switching on the distance between the vehicles and the
    height above the landing surface. Call ``update`` once per sample."""

    zone: SafetyZone
    cfg: HybridConfig = field(default_factory=HybridConfig)
    descend_radius: float | None = None
    mode: PDMode = PDMode.HOLD
    retries: int = 0
    aborts: int = 0
    events: list = field(default_factory=list)
    _hold_since: float | None = None

    def _to(self, t: float, mode: PDMode, why: str) -> None:
        self.events.append((t, mode.value, why))
        self.mode = mode

    def update(self, t: float, dx: float, dy: float, h_rel: float) -> PDMode:
        r = float(self.zone.radius(dx, dy))
        rd = self.zone.ds if self.descend_radius is None else self.descend_radius
        if self.mode in (PDMode.HOLD, PDMode.DESCEND):
            depth = max(float(self.zone.h_min(dx, dy)), 0.0) - h_rel
            if depth > self.cfg.danger_tol:
                self.aborts += 1
                self._to(t, PDMode.ABORT, f"inside the danger zone by {depth:.2f} m (r {r:.2f} m, h {h_rel:.2f} m)")
            elif h_rel <= self.cfg.h_cut:
                if r <= self.zone.dl:
                    self._to(t, PDMode.LANDED, f"touchdown {r:.2f} m from the centre")
                else:
                    self.aborts += 1
                    self._to(t, PDMode.ABORT, f"touchdown height {r:.2f} m from the centre (> dl): go around")
            elif r < rd and self.mode == PDMode.HOLD:
                self._to(t, PDMode.DESCEND, f"close: radius {r:.2f} m")
            elif r >= rd and self.mode == PDMode.DESCEND:
                self._to(t, PDMode.HOLD, f"left the descent area: radius {r:.2f} m")
        if self.mode == PDMode.ABORT and h_rel >= self.cfg.safe_altitude - 0.1:
            self._to(t, PDMode.SAFE_HOLD, f"safe altitude {h_rel:.2f} m reached")
            self._hold_since = t
        if self.mode == PDMode.SAFE_HOLD and t - self._hold_since >= self.cfg.rearm_s - 1e-9:
            if self.retries >= self.cfg.max_retries:
                self._to(t, PDMode.FAILED, f"giving up after {self.retries} retries")
            else:
                self.retries += 1
                self._to(t, PDMode.HOLD, f"retry {self.retries}")
        return self.mode


# ------------------------------------------------------------------ quadcopter / boat PD
@dataclass
class PDVerticalConfig:
    """What the supervisor reads from ``controller.vertical.cfg``: the safety zone, the
    motor cut-off height (m) and the vertical-speed command limits (m/s)."""

    zone: SafetyZone
    h_cut: float = 0.05
    u_min: float = -2.5
    u_max: float = 2.5
    td_rate: float = -0.3


@dataclass
class PDVertical:
    cfg: PDVerticalConfig
