"""Incremental RTK / moving-baseline solver: ``RtkSolver(options).update(rover, base, nav)``.

Per epoch (RTKLIB rtkpos.c's relpos, written anew and vectorized):
  1. zero-difference rows of both receivers (:mod:`gnss.rtk.zd`); the base rows and model are
     cached while the same base epoch is reused (age of differential grows);
  2. time update of the baseline (static: none; kinematic: constant velocity or white noise;
     moving-base: as kinematic) and of the ambiguities (tiny random walk);
  3. slips (LLI, lock time, geometry-free, Doppler) and outages reset/drop single ambiguities,
     new (satellite, slot) pairs get an ambiguity from phase - code;
  4. DD phase and code innovations with the D diag(var) D^T covariance; innovation test
     (|v| > k sigma or > max) rejects rows, repeated phase rejection resets the ambiguity;
  5. Kalman update, then integer resolution (:mod:`gnss.rtk.ar`), validation of the fixed
     phase residuals, and for fix-and-hold the fixed constraints fed back.
The state is the baseline b = rover - base (ECEF), so RTK (known base) and moving-base
(base = its own SPP each epoch) share every line; the solution is rover = base + b.
"""

from __future__ import annotations

import math
import statistics

import numpy as np

from gnss.geodesy import ecef_to_geodetic, enu_rotation
from gnss.models.antex import ReceiverAntenna, load_antex
from gnss.models.ephemeris import EphemerisStore
from gnss.obs import CLIGHT, Epoch
from gnss.rtk.ar import ArOutcome, dd_ambiguity_map, resolve_state
from gnss.rtk.dd import SingleDiff, dd_operator, match, references
from gnss.rtk.glonass import GlonassAr
from gnss.rtk.options import RtkOptions
from gnss.rtk.slipdetect import SlipDetector
from gnss.rtk.state import AmbInfo, FilterState, process_noise_cv
from gnss.rtk.zd import ZdObs, build_zd, build_zd_many, model, slip_flags
from gnss.solution.model import Q_FIX, Q_FLOAT, Q_NONE, Solution
from gnss.spp.solver import SppOptions, SppSolver

VAR_POS_INIT = 30.0 ** 2     # [m^2] position from SPP
MAX_GAP_S = 120.0            # longer gaps restart the baseline from SPP


class RtkSolver:
    """Epoch-in, solution-out RTK filter (thread-unsafe; one per rover/base pair).

    ``update(rover_epoch, base_epoch, nav)``: ``base_epoch`` None reuses the last base epoch
    (late/slow corrections) while its age is within ``options.max_age_s``; ``nav`` may keep
    filling (live streams). Base position: ``options.base_pos``, else :meth:`set_base_position`
    (e.g. from RTCM 1005/1006); moving-base mode uses the base's SPP. The returned
    :class:`gnss.solution.Solution` has the rover ECEF in ``pos``, the base in ``base_pos``
    (so ``pos - base_pos`` is the baseline), status 1 fix / 2 float / 5 single / 0 none.
    """

    def __init__(self, options: RtkOptions = RtkOptions()) -> None:
        self.opt = options
        kin_dyn = options.mode != "static" and options.dynamics
        self.st = FilterState(npos=6 if kin_dyn else 3)
        self.base_pos = None if options.base_pos is None else np.array(options.base_pos, float)
        spp_opts = SppOptions(systems=options.systems)
        self._spp_opts = spp_opts
        self._rover_spp: SppSolver | None = None
        self._base_spp: SppSolver | None = None
        self._slip_r = SlipDetector(options.slip_gf_m, options.slip_doppler_cycles)
        self._slip_b = SlipDetector(options.slip_gf_m, options.slip_doppler_cycles)
        self._base_epoch: Epoch | None = None
        self._base_zd: ZdObs | None = None
        self._prefetched: dict[int, tuple] = {}
        self._base_model = None
        self._base_slips: set = set()
        self._rover_slips: set = set()
        self._base_sol: Solution | None = None
        self._t_prev: float | None = None
        self._nfix = 0
        # GLONASS AR: on or not, calibrated inter-channel biases; glonass.set_receivers(rover,
        # base) with the logs' receiver types (RTCM 1033 / RINEX) lets "auto" skip calibration
        self.glonass = GlonassAr(options.glonass_ar)
        self._antennas: dict[str, ReceiverAntenna | None] = {"rover": None, "base": None}
        if options.antex_path is not None:
            atx = load_antex(options.antex_path)
            for which, name in (("rover", options.rover_antenna),
                                ("base", options.base_antenna)):
                if name is not None:
                    self._antennas[which] = atx.find(name)
        self.stats = {"epochs": 0, "fixed": 0, "float": 0, "single": 0, "none": 0,
                      "rejected_rows": 0, "amb_resets": 0, "slips": 0, "hold_updates": 0,
                      "fix_rejected_validation": 0, "length_updates": 0, "restarts": 0}

    # ------------------------------------------------------------------------------------
    def set_antennas(self, rover: str | None = None, base: str | None = None) -> None:
        """Antenna types (``"LEIAR25.R3 NONE"``) of receivers whose name the options do not
        give, e.g. from the logs' RTCM 1008/1033; looked up in ``options.antex_path``
        (ValueError when that is None or the name is not in the file). Options' names win."""
        if self.opt.antex_path is None:
            raise ValueError("set_antennas needs options.antex_path (an ANTEX file)")
        atx = load_antex(self.opt.antex_path)
        for which, name in (("rover", rover), ("base", base)):
            if name is not None and self._antennas[which] is None:
                self._antennas[which] = atx.find(name)

    @property
    def antennas(self) -> dict[str, ReceiverAntenna | None]:
        """Receiver antenna models in use, ``{"rover": ..., "base": ...}`` (None: none)."""
        return dict(self._antennas)

    def _check_antennas(self) -> None:
        if self.opt.antex_path is not None:
            missing = [w for w, a in self._antennas.items() if a is None]
            if missing:
                raise ValueError(f"antex_path {self.opt.antex_path}: no antenna type for the "
                                 f"{' and '.join(missing)} (give {missing[0]}_antenna, or "
                                 "logs with RTCM 1008/1033 or a RINEX ANT # / TYPE)")

    def set_base_position(self, ecef) -> None:
        """Known base antenna position ECEF [m] (RTK modes); ignored in moving-base mode."""
        self.base_pos = np.asarray(ecef, float)

    def prefetch_base(self, epochs: list[Epoch], nav: EphemerisStore) -> None:
        """Prepare the zero-difference rows of base epochs that :meth:`update` will be given
        later (post-processing knows them ahead): their satellite states are evaluated in
        one vectorized call instead of one per epoch. Results are unchanged; epochs never
        passed to ``update`` are simply dropped at the next prefetch."""
        zds = build_zd_many(list(epochs), nav, self.opt.systems, self.opt.frequencies)
        self._prefetched = {id(e): (e, nav, z) for e, z in zip(epochs, zds)}

    def _spp(self, which: str, nav: EphemerisStore, epoch: Epoch) -> Solution:
        attr = "_rover_spp" if which == "rover" else "_base_spp"
        s = getattr(self, attr)
        if s is None or s.store is not nav:
            s = SppSolver(nav, self._spp_opts)
            setattr(self, attr, s)
        return s.solve(epoch)

    def _set_base(self, base_epoch: Epoch, nav: EphemerisStore) -> str:
        """Cache the rows and model of a new base epoch; '' or why it cannot be used."""
        self._base_epoch = base_epoch
        hit = self._prefetched.pop(id(base_epoch), None)
        if hit is not None and hit[0] is base_epoch and hit[1] is nav:
            self._base_zd = hit[2]
        else:
            self._base_zd = build_zd(base_epoch, nav, self.opt.systems, self.opt.frequencies)
        self._base_slips = self._slip_b.detect(self._base_zd)
        self._base_model = None
        if self.opt.mode == "moving-base":
            sol = self._spp("base", nav, base_epoch)
            self._base_sol = sol
            if not sol.ok:
                return f"no base SPP: {sol.reason}"
            pos = sol.pos
        else:
            if self.base_pos is None:
                return "no base position (give options.base_pos or RTCM 1005/1006)"
            pos = self.base_pos
        self._base_xyz = np.array(pos, float)
        self._base_model = model(self._base_zd, self._base_xyz, self.opt.tropo,
                                 self._antennas["base"])
        return ""

    # ------------------------------------------------------------------------------------
    def update(self, rover: Epoch, base: Epoch | None, nav: EphemerisStore) -> Solution:
        """Process one rover epoch with the base epoch matched to it (or None)."""
        opt = self.opt
        if self.stats["epochs"] == 0:
            self._check_antennas()
        self.stats["epochs"] += 1
        why = ""
        if base is not None and base is not self._base_epoch:
            why = self._set_base(base, nav)
        elif self._base_epoch is None:
            why = "no base observations yet"
        age = rover.time - self._base_epoch.time if self._base_epoch is not None else math.inf
        if not why and self._base_model is None:
            why = "base epoch unusable"
        if not why and abs(age) > opt.max_age_s:
            why = f"age of differential {age:.1f} s > {opt.max_age_s:g} s"
        rz = build_zd(rover, nav, opt.systems, opt.frequencies, self._base_zd)
        # Slips seen while no differential solution is possible still count later.
        self._rover_slips |= self._slip_r.detect(rz)
        if why:
            return self._single(rover, nav, why, age)
        t = rover.time.seconds
        if opt.ar == "instantaneous" or not self.st.initialized or (
                self._t_prev is not None and abs(t - self._t_prev) > MAX_GAP_S):
            sol = self._spp("rover", nav, rover)
            if not sol.ok:
                return self._fail(rover, f"no rover SPP to start from: {sol.reason}", age)
            self.st.init_position(sol.pos - self._base_xyz, VAR_POS_INIT)
            self._nfix = 0
        else:
            self._predict(t - self._t_prev)
        self._t_prev = t
        for info in self.st.info.values():
            info.outage += 1
        # Slips of either receiver reset that ambiguity only.
        slipped = (self._rover_slips | self._base_slips) & set(self.st.amb)
        if slipped:
            self.stats["slips"] += len(slipped)
            self.st.remove_ambiguities(slipped)
        self._base_slips = set()
        self._rover_slips = set()
        return self._measure(rover, rz, age, nav)

    # ------------------------------------------------------------------------------------
    def _predict(self, dt: float) -> None:
        st, opt = self.st, self.opt
        if opt.mode != "static":
            if st.npos == 6:
                F = np.eye(6)
                F[:3, 3:] = np.eye(3) * dt
                x6 = F @ st.x[:6]
                P = st.P.copy()
                P[:6, :] = F @ P[:6, :]
                P[:, :6] = P[:, :6] @ F.T
                rover = self._base_xyz + st.x[:3]
                lat, lon, _ = ecef_to_geodetic(rover)
                q = np.array([opt.accel_h_mps2 ** 2, opt.accel_h_mps2 ** 2, opt.accel_v_mps2 ** 2])
                P[:6, :6] += process_noise_cv(abs(dt), q, enu_rotation(lat, lon))
                st.x[:6] = x6
                st.P = P
            else:
                st.P[:3, :] = 0.0
                st.P[:, :3] = 0.0
                st.P[:3, :3] = np.eye(3) * VAR_POS_INIT
        n = st.npos
        if st.x.size > n:
            idx = np.arange(n, st.x.size)
            st.P[idx, idx] += opt.amb_process_noise ** 2 * abs(dt)

    def _measure(self, rover: Epoch, rz: ZdObs, age: float, nav: EphemerisStore,
                 restarted: bool = False) -> Solution:
        opt, st = self.opt, self.st
        bz, bm = self._base_zd, self._base_model
        rpos = self._base_xyz + st.x[:3]
        rm = model(rz, rpos, opt.tropo, self._antennas["rover"])
        sd = match(rz, rm, bz, bm, math.radians(opt.elev_mask_deg), opt.phase_sigma_a_m,
                   opt.phase_sigma_b_m, opt.code_phase_ratio, opt.qzss_as_gps)
        if sd.n < 2:
            return self._fail(rover, f"{sd.n} signals common to rover and base", age)
        keys = sd.keys()
        _, r_half = slip_flags(rz)
        _, b_half = slip_flags(bz)
        half = (r_half[sd.ir] | b_half[sd.ib]).tolist()
        # New ambiguities, or the signal code changed under an existing one.
        for i, (k, codes) in enumerate(zip(keys, zip(rz.code[sd.ir].tolist(),
                                                     bz.code[sd.ib].tolist()))):
            info = st.info.get(k)
            if info is not None and info.codes != codes:
                st.remove_ambiguities([k])
                info = None
            if info is None:
                n0 = (sd.sd_l[i] - sd.sd_p[i]) / sd.lam[i]
                info = AmbInfo(codes, sd.lam[i])
                st.add_ambiguity(k, n0, opt.amb_init_sigma_cycles ** 2, info)
            info.half_cycle = half[i]
        cols = np.array([st.amb[k] for k in keys], int)
        use_l = np.ones(sd.n, bool)
        use_p = np.ones(sd.n, bool)
        self._xlin = st.x[:3].copy()
        for attempt in range(8):
            H, v, R, m = self._dd_system(sd, cols, use_l, use_p)
            if len(v) == 0:
                return self._fail(rover, "no double differences (one satellite per group)", age)
            vp = v[m["n_l"]:m["n_l"] + m["n_p"]]
            if attempt == 0 and not restarted and len(vp) >= 3 and \
                    statistics.median(np.abs(vp).tolist()) > opt.max_innovation_m / 3.0:
                # Most code DDs disagree with the predicted baseline: the filter has lost the
                # rover (long outage, wrong dynamics). Restart from SPP.
                sol = self._spp("rover", nav, rover)
                if not sol.ok:
                    return self._fail(rover, f"filter lost and no SPP: {sol.reason}", age)
                self.stats["restarts"] += 1
                self.st.init_position(sol.pos - self._base_xyz, VAR_POS_INIT)
                self._nfix = 0
                return self._measure(rover, rz, age, nav, restarted=True)
            S_diag = ((H @ st.P) * H).sum(axis=1) + np.diag(R)
            w = np.abs(v) / np.sqrt(S_diag)
            bad = (w > opt.reject_sigma) | (np.abs(v) > opt.max_innovation_m)
            if not bad.any():
                break
            self.stats["rejected_rows"] += 1
            self._reject(sd, keys, m, bad, w, use_l, use_p)
        self._last_sys = (m, np.diag(R)[:m["n_l"]].copy())
        st.update(H, v, R)
        if opt.baseline_length_m is not None:
            self._length_constraint()
        used = np.zeros(sd.n, bool)
        used[m["rows_l"]] = True
        used[m["refs"]] = True
        for i in np.flatnonzero(used).tolist():
            info = st.info[keys[i]]
            info.outage = 0
            info.lock += 1
            info.rejects = 0
        sol = self._solution(rover, rz, sd, used, age)
        # Solution time = reception time: the epoch tag minus the rover clock, which the
        # undifferenced code residuals carry (median over one system: no inter-system bias).
        sys1 = rz.sat.astype("U1")
        sysk = "G" if np.any(sys1 == "G") else (rz.sat[0][0] if rz.n else "")
        sel = sys1 == sysk if sysk else np.zeros(0, bool)
        if sel.any():
            res_p = model(rz, sol.pos, opt.tropo, self._antennas["rover"]).res_p
            dtr = statistics.median(res_p[sel].tolist()) / CLIGHT
            if abs(dtr) < 1.0:
                sol.time = rover.time - dtr
                sol.clock_m = {sysk: dtr * CLIGHT}
        # Ambiguities rejected on 2 consecutive epochs or missing too long: drop them.
        drop = [k for k, inf in st.info.items()
                if inf.rejects >= 2 or inf.outage > opt.max_outage_epochs]
        if drop:
            self.stats["amb_resets"] += sum(1 for k in drop if st.info[k].rejects >= 2)
            st.remove_ambiguities(drop)
        return sol

    def _length_constraint(self) -> None:
        """Known antenna separation |b| = L as a measurement, by the iterated EKF: |b| is
        relinearized at each iterate, so a loose float baseline does not bias the update."""
        st, L0 = self.st, self.opt.baseline_length_m
        x0, P0 = st.x, st.P
        # While the baseline is still metres uncertain (first SPP-differenced epochs) the
        # sphere |b| = L is far from linear over the uncertainty and a tight constraint
        # would make the float solution over-confident: wait for the phase to converge.
        if np.trace(P0[:3, :3]) > (0.1 * max(L0, 1.0)) ** 2:
            return
        r = self.opt.baseline_sigma_m ** 2
        xi = x0.copy()
        for _ in range(5):
            b = xi[:3]
            L = float(np.linalg.norm(b))
            if L < 1e-6:
                return
            h = np.zeros(x0.size)
            h[:3] = b / L
            Ph = P0 @ h
            s = float(h @ Ph) + r
            k = Ph / s
            x_new = x0 + k * (L0 - L - h @ (x0 - xi))
            done = np.linalg.norm(x_new[:3] - xi[:3]) < 1e-5
            xi = x_new
            if done:
                break
        st.x = xi
        self.stats["length_updates"] += 1
        P = P0 - np.outer(k, Ph)
        st.P = 0.5 * (P + P.T)

    def _reject(self, sd, keys, m, bad, w, use_l, use_p) -> None:
        """Drop the worst row; when most of a group's DDs fail together, blame its reference
        satellite (an undetected slip on the reference spoils every DD of the group)."""
        n_l = m["n_l"]
        j = int(np.argmax(np.where(bad, w, -1.0)))
        phase = j < n_l
        rows = m["rows_l"] if phase else m["rows_p"]
        jj = j if phase else j - n_l
        sel = bad[:n_l] if phase else bad[n_l:n_l + m["n_p"]]
        i = rows[jj]
        g = sd.group[i]
        in_g = sd.group[rows] == g
        if in_g.sum() >= 2 and (sel & in_g).sum() > 0.5 * in_g.sum():
            i = self._last_ref[g]
        mask = use_l if phase else use_p
        mask[i] = False
        if phase:
            self.st.info[keys[i]].rejects += 1

    def _dd_system(self, sd: SingleDiff, cols: np.ndarray, use_l: np.ndarray,
                   use_p: np.ndarray):
        """H, innovations v = z - h(x), covariance R of the phase DDs then the code DDs;
        ``m`` describes the blocks (counts, SD rows)."""
        st = self.st
        ref = references(sd, use_l & use_p)
        self._last_ref = ref
        Dl, rows_l = dd_operator(sd, use_l, ref)
        Dp, rows_p = dd_operator(sd, use_p, ref)
        nx = st.x.size
        # Ambiguity part of the phase rows, D (diag(lam) at the SD columns), set directly:
        # +lam of the satellite, -lam of its group's reference.
        k = np.arange(len(rows_l))
        refs_l = ref[sd.group[rows_l]]
        Hamb = np.zeros((len(rows_l), nx))
        Hamb[k, cols[rows_l]] = sd.lam[rows_l]
        Hamb[k, cols[refs_l]] = -sd.lam[refs_l]
        mlos = -sd.los
        Hl = Hamb.copy()
        Hl[:, :3] += Dl @ mlos
        Hp = np.zeros((len(rows_p), nx))
        Hp[:, :3] = Dp @ mlos
        vl = Dl @ sd.sd_l - Hamb @ st.x
        vp = Dp @ sd.sd_p
        nl, npr = len(rows_l), len(rows_p)
        ntot = nl + npr
        R = np.zeros((ntot, ntot))
        R[:nl, :nl] = (Dl * sd.var_l) @ Dl.T
        R[nl:nl + npr, nl:nl + npr] = (Dp * sd.var_p) @ Dp.T
        m = {"n_l": nl, "n_p": npr, "rows_l": rows_l, "rows_p": rows_p,
             "refs": ref[ref >= 0], "Dl": Dl, "Hamb": Hamb}
        return np.vstack([Hl, Hp]), np.concatenate([vl, vp]), R, m

    # ------------------------------------------------------------------------------------
    def _solution(self, rover: Epoch, rz: ZdObs, sd: SingleDiff, used: np.ndarray,
                  age: float) -> Solution:
        opt, st = self.opt, self.st
        sol = Solution(time=rover.time, age_s=float(age))
        sol.base_pos = self._base_xyz.copy()
        out = self._resolve(sd, used) if opt.ar != "off" else None
        if out is not None and out.fixed:
            x, P = out.x, out.P
            sol.status, sol.ratio = Q_FIX, out.ratio
            sol.quality = f"fix {out.n_fixed}/{out.n_amb}" + (
                f", ratio >= {out.ratio:g}" if out.ratio_is_lower_bound else "")
            self._nfix += 1
            self.stats["fixed"] += 1
            if opt.ar == "fix-and-hold" and self._nfix >= opt.hold_after and \
                    self._ar_sats >= opt.min_hold_sats:
                R = np.eye(len(out.z)) * opt.hold_sigma_cycles ** 2
                st.update(out.C, out.z - out.C @ st.x, R)
                self.stats["hold_updates"] += 1
        else:
            x, P = st.x, st.P
            sol.status = Q_FLOAT
            sol.ratio = 0.0 if out is None else out.ratio
            sol.quality = "float"
            sol.reason = "" if out is None else out.reason
            self._nfix = 0
            self.stats["float"] += 1
        sol.pos = self._base_xyz + x[:3]
        sol.cov = P[:3, :3].copy()
        if st.npos == 6:
            sol.vel = x[3:6].copy()
            sol.vel_cov = P[3:6, 3:6].copy()
        sats = sorted(set(sd.sat[used].tolist()))
        sol.sats = tuple(sats)
        sol.ns = len(sats)
        return sol

    def _resolve(self, sd: SingleDiff, used: np.ndarray) -> ArOutcome:
        opt, st = self.opt, self.st
        el_mask = math.radians(opt.ar_elev_mask_deg)
        keys = sd.keys()
        elig = used & (sd.el >= el_mask)
        for i in np.flatnonzero(elig).tolist():
            k = keys[i]
            inf = st.info[k]
            if inf.half_cycle or inf.lock < opt.min_lock_epochs or \
                    (k[0][0] == "R" and not self.glonass.eligible(k[1])):
                elig[i] = False
        idx = np.flatnonzero(elig)
        # Groups with a single eligible satellite contribute no DD: do not count them.
        idx = idx[np.bincount(sd.group[idx], minlength=len(sd.groups))[sd.group[idx]] >= 2]
        n_sats = len(set(sd.sat[idx].tolist()))
        self._ar_sats = n_sats
        if n_sats < opt.min_fix_sats:
            return ArOutcome(False, st.x, st.P, np.zeros((0, st.x.size)), np.zeros(0), 0, 0,
                             0.0, 0.0, f"{n_sats} satellites for AR, fewer than "
                                       f"{opt.min_fix_sats}")
        cols = np.array([st.amb[keys[i]] for i in idx], int)
        T, pri = dd_ambiguity_map(cols, sd.group[idx], sd.el[idx], st.x.size)
        is_glo = sd.sat[idx].astype("U1") == "R"
        off = self.glonass.offsets(T, cols, sd.lam[idx], sd.slot[idx], is_glo)
        out = resolve_state(st.x, st.P, T, np.degrees(pri), opt.ratio, opt.ratio_adaptive,
                            opt.min_fix_ambiguities, opt.min_success, opt.partial_ar, off)
        if out.fixed and not self._validate(sd, used, out.x):
            self.stats["fix_rejected_validation"] += 1
            out = ArOutcome(False, st.x, st.P, out.C[:0], out.z[:0], out.n_amb, 0, out.ratio,
                            out.success_rate, "fixed phase residuals failed validation")
        if out.fixed and not self.glonass.on and opt.glonass_ar == "auto" and \
                self.glonass.test_fixed(sd, used, st, math.radians(opt.ar_elev_mask_deg),
                                     opt.min_lock_epochs, out.x, out.P):
            self.stats["glonass_ar_on_epoch"] = self.stats["epochs"]
        return out

    def _validate(self, sd: SingleDiff, used: np.ndarray, xa: np.ndarray) -> bool:
        """Fixed-solution phase DD residuals within 4 sigma (RTKLIB valpos), evaluated
        linearly about the epoch's linearization point with the epoch's DD operator."""
        m, r_diag = self._last_sys
        if m["n_l"] == 0:
            return True
        Dl = m["Dl"]
        res = Dl @ sd.sd_l - (Dl @ (-sd.los)) @ (xa[:3] - self._xlin) - m["Hamb"] @ xa
        return bool(np.all(res ** 2 <= 16.0 * r_diag))

    def _single(self, rover: Epoch, nav: EphemerisStore, why: str, age: float) -> Solution:
        sol = self._spp("rover", nav, rover)
        sol.age_s = 0.0 if not math.isfinite(age) else float(age)
        if sol.ok:
            sol.reason = why
            self.stats["single"] += 1
            if self._base_epoch is not None and self.opt.mode != "moving-base" and \
                    self.base_pos is not None:
                sol.base_pos = self.base_pos.copy()
        else:
            self.stats["none"] += 1
        return sol

    def _fail(self, rover: Epoch, why: str, age: float) -> Solution:
        self.stats["none"] += 1
        return Solution(time=rover.time, status=Q_NONE, reason=why,
                        age_s=float(age) if math.isfinite(age) else 0.0)
