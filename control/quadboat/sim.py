"""Closed-loop simulation of the quadcopter/boat landing on the nonlinear models
(3.18 with the thrust law, 3.21), with wind and heave disturbances. Used by
the tests and the benchmark."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from control.mpc.linear_model import rk4_step
from control.quadboat.controller import LandingCommand, QuadBoatLandingController, QuadBoatState
from control.quadboat.model import SineHeave, boat_nonlinear, quad_nonlinear


@dataclass
class SimLog:
    t: np.ndarray
    drone: np.ndarray      # (T, 12) nonlinear drone state
    boat: np.ndarray       # (T, 4) [x, y, v, chi]
    heave: np.ndarray      # (T,) deck height
    status: list
    solve_time: np.ndarray  # (T,) seconds per controller step
    commands: list
    touchdown_time: float | None = None
    touchdown_rel_vz: float | None = None
    touchdown_offset: tuple | None = None
    failures: int = 0
    replays: int = 0  # failed steps bridged by replaying the last verified plan (6.2.1)
    aborted: bool = False
    extra: dict = field(default_factory=dict)

    @property
    def dx(self):
        return self.drone[:, 0] - self.boat[:, 0]

    @property
    def dy(self):
        return self.drone[:, 1] - self.boat[:, 1]

    @property
    def h_rel(self):
        return self.drone[:, 2] - self.heave


def measure(ctrl: QuadBoatLandingController, drone: np.ndarray, boat: np.ndarray) -> QuadBoatState:
    chi0 = ctrl.setup.psi0
    x_h = np.array([drone[0] - boat[0], drone[1] - boat[1], drone[3], drone[4], drone[6], drone[7],
                    drone[9], drone[10], boat[2], boat[3] - chi0])
    return QuadBoatState(x_h, drone[2], drone[5], drone[8])


def simulate_landing(ctrl: QuadBoatLandingController, drone0, boat0, T: float, accel_ext=None,
                     heave: SineHeave | None = None, replay_steps: int = 5,
                     predict_heave: bool = True, warm: bool = True) -> SimLog:
    """Run Algorithm 2 at the controller's sample time until touchdown or T.

    ``predict_heave=False`` hides the deck motion from the controller (it
    plans for a flat deck) while the simulated deck still moves.
    On a failed controller step the supervisor replays the last verified plan
    for up to ``replay_steps`` samples (section 6.2.1), then aborts.
    """
    dt, N = ctrl.setup.dt, ctrl.setup.N
    heave = heave or SineHeave(0.0)
    drone, boat = np.asarray(drone0, float).copy(), np.asarray(boat0, float).copy()
    ts, D, Bt, Hv, st, stime, cmds = [], [], [], [], [], [], []
    plan, plan_age, fails, replays = None, 0, 0, 0
    replayed = []
    qp_times, cpu_times = [], []
    log = None
    steps = int(round(T / dt))
    for i in range(steps + 1):
        t = i * dt
        tk = t + dt * np.arange(N + 1)
        ts.append(t), D.append(drone.copy()), Bt.append(boat.copy()), Hv.append(float(heave.z(t)))
        if predict_heave:
            step = ctrl.step(measure(ctrl, drone, boat), heave.z(tk), heave.zdot(tk), warm=warm)
        else:
            m = measure(ctrl, drone, boat)
            m.h -= float(heave.z(t))  # the drone only knows its height above the deck
            step = ctrl.step(m, warm=warm)
        st.append(step.status.value)
        stime.append(step.solve_time)
        qp_t = sum(r.solve_time for r in (step.horizontal, step.vertical) if r is not None)
        qp_times.append(qp_t)
        cpu_times.append(step.cpu_time)
        if step.status.value == "motor_cutoff":
            cmds.append(step.command)
            log = dict(touchdown_time=t, touchdown_rel_vz=float(drone[5] - heave.zdot(t)),
                       touchdown_offset=(float(drone[0] - boat[0]), float(drone[1] - boat[1])))
            break
        if step.ok:
            cmd = step.command
            plan = (step.horizontal.u_pred, step.vertical.u_pred)
            plan_age = 0
        else:
            fails += 1
            plan_age += 1
            if plan is None or plan_age >= min(replay_steps, N):
                log = dict(aborted=True)
                break
            # explicitly a replay of the plan made plan_age samples ago, never a fresh solution
            replays += 1
            uh, uv = plan[0][plan_age], plan[1][plan_age]
            cmd = LandingCommand(float(uh[0]), float(uh[1]), 0.0, float(uv[0]), float(uh[2]),
                                 ctrl.setup.psi0 + float(uh[3]))
        cmds.append(cmd)
        replayed.append(not step.ok)
        u_d = np.array([cmd.phi, cmd.theta, cmd.psidot, cmd.vz])
        u_b = np.array([cmd.v_usv, cmd.chi_usv])
        drone = rk4_step(lambda x, u, t: quad_nonlinear(x, u, t, ctrl.setup.quad, accel_ext), drone, u_d, dt, t=t)
        boat = rk4_step(lambda x, u, t: boat_nonlinear(x, u, t, ctrl.setup.boat), boat, u_b, dt, t=t)
    out = SimLog(np.array(ts), np.array(D), np.array(Bt), np.array(Hv), st, np.array(stime), cmds, failures=fails,
                 replays=replays, extra={"qp_time": np.array(qp_times), "cpu_time": np.array(cpu_times),
                                         "replayed": np.array(replayed, bool)})
    for k, v in (log or {}).items():
        setattr(out, k, v)
    return out
