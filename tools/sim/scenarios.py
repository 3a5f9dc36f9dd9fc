"""Named simulation scenarios (thesis 4.5 / 6.4 quadcopter-on-boat landings).

All lengths m, times s, angles rad, accelerations m/s^2. Frames: local ENU
(x east, y north, z up); the boat sails along chi = 0 (east) at v_ref.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np


# link time between two short outages: bursts closer than this would be one longer outage,
# which is the long-outage scenario's case (abort after m samples), not the bursts'
BURST_GAP_S = 1.0


@dataclass(frozen=True)
class WaveComponent:
    """One heave sinusoid: amplitude (m), period (s); the phase is drawn per run."""

    amplitude: float
    period: float


@dataclass(frozen=True)
class Gust:
    """A wind gust: horizontal acceleration of `magnitude` m/s^2 (drone only) for `duration` s,
    starting at a time drawn uniformly from `start` (s), direction uniform in angle."""

    magnitude: float
    duration: float
    start: tuple = (4.0, 9.0)


@dataclass(frozen=True)
class GnssErrorModel:
    """Fix/float/outage statistics of the moving-baseline RTK solution (per 10 Hz epoch).

    sigma_*: 1-sigma noise of the relative position (m) in each state (horizontal, vertical);
    float_bias: 1-sigma of the slowly varying float bias (first-order Gauss-Markov, tau_float s);
    mtbf_fix_s: mean time in fix before it is lost; time_to_fix_s: mean float time before re-fix;
    outage_rate_per_s / outage_s: data gaps (no solution at all); abs_sigma: the absolute
    (single-point) position noise of each vehicle's own solution; vel_sigma: Doppler velocity noise."""

    sigma_fix_h: float = 0.015
    sigma_fix_v: float = 0.025
    sigma_float_h: float = 0.05
    sigma_float_v: float = 0.08
    float_bias: float = 0.3
    tau_float: float = 20.0
    mtbf_fix_s: float = 600.0
    time_to_fix_s: float = 5.0
    outage_rate_per_s: float = 0.0
    outage_s: float = 1.0
    abs_sigma: float = 1.0
    vel_sigma: float = 0.05
    rate_hz: float = 10.0
    start_fixed: bool = True


@dataclass(frozen=True)
class Scenario:
    """One landing setup. start_*: ranges (lo, hi) of the random initial relative position of
    the drone (radius from the boat, bearing, height above the deck) and its initial speed.
    comm_outage: (earliest start, latest start, duration) of a total link outage, or None;
    comm_bursts: (mean interval, shortest, longest duration) of repeated short total outages
    (durations uniform; each starts BURST_GAP_S plus an exponential time with that mean after
    the previous one ended, from the supervisor's take-over to t_max), or None."""

    name: str
    description: str
    v_ref: float = 2.0
    waves: tuple = (WaveComponent(0.8, 10.0),)
    gusts: tuple = ()
    steady_wind: float = 0.0
    comm_delay_s: float = 0.075
    comm_loss: float = 0.02
    comm_outage: tuple | None = None
    comm_bursts: tuple | None = None
    # what the boat does when no command has arrived for 0.5 s: "nominal" (reference course and
    # speed) or "stop" (throttle cut, the thesis 6.6 boat that "stops applying control inputs")
    boat_no_command: str = "nominal"
    gnss: GnssErrorModel = field(default_factory=GnssErrorModel)
    accel_noise: float = 0.05     # IMU white noise per 50 Hz sample, m/s^2
    gyro_noise: float = 0.005     # rad/s
    accel_bias: float = 0.02      # constant bias draw 1-sigma, m/s^2
    start_radius: tuple = (10.0, 25.0)
    start_bearing: tuple = (-np.pi, np.pi)
    start_height: tuple = (8.0, 12.0)
    start_speed: tuple = (0.0, 2.0)
    t_max: float = 60.0
    ctrl_dt: float = 0.1
    est_dt: float = 0.02

    def __post_init__(self):
        if self.boat_no_command not in ("nominal", "stop"):
            raise ValueError(f"Scenario {self.name!r}: boat_no_command must be 'nominal' or 'stop', "
                             f"got {self.boat_no_command!r}")
        if self.comm_bursts is not None:
            try:
                every, d_lo, d_hi = (float(v) for v in self.comm_bursts)
                ok = every > 0 and 0 < d_lo <= d_hi
            except (TypeError, ValueError):  # not three numbers
                ok = False
            if not ok:
                raise ValueError(f"Scenario {self.name!r}: comm_bursts must be (mean interval > 0, shortest > 0, "
                                 f"longest >= shortest) in s, got {self.comm_bursts!r}")

    def outages(self, rng: np.random.Generator, t_start: float) -> list[tuple[float, float]]:
        """Total link outages (start, end) in s of simulation time for one run; t_start: when the
        supervisor takes over. The single outage is drawn first, so adding bursts to a scenario
        leaves its other random draws as they were."""
        out = []
        if self.comm_outage is not None:
            lo, hi, dur = self.comm_outage
            t0 = t_start + rng.uniform(lo, hi)
            out.append((t0, t0 + dur))
        if self.comm_bursts is not None:
            every, d_lo, d_hi = self.comm_bursts
            t = t_start
            while True:
                t += rng.exponential(every)
                if t >= t_start + self.t_max:
                    break
                d = rng.uniform(d_lo, d_hi)
                out.append((t, t + d))
                t += d + BURST_GAP_S
        return sorted(out)

    def with_(self, **kw) -> "Scenario":
        return replace(self, **kw)


SCENARIOS = {
    "quad-boat": Scenario(
        "quad-boat", "M100 on a boat at 2 m/s, 0.8 m / 10 s heave plus a 0.1 m / 4 s chop, Wi-Fi 75 ms "
        "with 2 % packet loss, RTK fix with rare float periods.",
        waves=(WaveComponent(0.8, 10.0), WaveComponent(0.1, 4.0))),
    "quad-boat-waves-gust": Scenario(
        "quad-boat-waves-gust", "quad-boat with a second swell (0.25 m / 6 s), 1.5 m/s steady wind "
        "disturbance and a 3 m/s^2 gust of 1 s during the approach; fix loss ten times as frequent.",
        waves=(WaveComponent(0.8, 10.0), WaveComponent(0.25, 6.0)),
        gusts=(Gust(3.0, 1.0),), steady_wind=0.15,
        gnss=GnssErrorModel(mtbf_fix_s=60.0, time_to_fix_s=3.0)),
    "quad-boat-commloss": Scenario(
        "quad-boat-commloss", "quad-boat over a poor Wi-Fi link: 5 % packet loss and total outages of "
        "0.1-0.4 s (1-4 samples, below the supervisor's m = 5) every 4 s on average, which the "
        "supervisor bridges: data up to 0.3 s old (link delay and a lost packet), then up to m samples "
        "of the last optimal plan.",
        waves=(WaveComponent(0.8, 10.0), WaveComponent(0.1, 4.0)), comm_loss=0.05, comm_bursts=(4.0, 0.1, 0.4)),
    "quad-boat-commloss-long": Scenario(
        "quad-boat-commloss-long", "quad-boat with a total Wi-Fi outage of 2 s (20 controller samples, "
        "more than the supervisor's m = 5) starting between 3 and 8 s: the supervisor must abort "
        "safely, climb, and retry once the link is back.",
        waves=(WaveComponent(0.8, 10.0), WaveComponent(0.1, 4.0)), comm_outage=(3.0, 8.0, 2.0), t_max=90.0),
    "quad-boat-commloss-2.5s": Scenario(
        "quad-boat-commloss-2.5s", "thesis 6.6 / Fig 6.13: quad-boat with a total Wi-Fi outage of 2.5 s "
        "starting 4 s into the landing (no messages either way): centralized vs distributed MPC.",
        waves=(WaveComponent(0.8, 10.0), WaveComponent(0.1, 4.0)), comm_outage=(4.0, 4.0, 2.5), t_max=90.0),
    "quad-boat-commloss-2.5s-stop": Scenario(
        "quad-boat-commloss-2.5s-stop", "quad-boat-commloss-2.5s with the thesis' boat behaviour: without "
        "commands it cuts its throttle (speed command 0) instead of resuming its reference speed.",
        waves=(WaveComponent(0.8, 10.0), WaveComponent(0.1, 4.0)), comm_outage=(4.0, 4.0, 2.5), t_max=90.0,
        boat_no_command="stop"),
}


def get_scenario(name: str) -> Scenario:
    try:
        return SCENARIOS[name]
    except KeyError:
        raise ValueError(f"unknown scenario {name!r}; choose one of {', '.join(SCENARIOS)}") from None
