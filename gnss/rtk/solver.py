"""Incremental RTK / moving-baseline solver: ``RtkSolver(options).update(rover, base, nav)``.

Per epoch (RTKLIB rtkpos.c's relpos, written anew and vectorized):
  1. zero-difference rows of both receivers (:mod:`gnss.rtk.zd`); the base rows and model are
     cached while the same base epoch is reused (age of differential grows);
  2. time update of the baseline (static: none; kinematic: constant velocity or white noise;
     moving-base: as kinematic) and of the ambiguities (tiny random walk);
  3. slips (LLI, half-cycle flag, lock time, geometry-free, Doppler; a test that fires on
     most satellites epoch after epoch is switched off for that receiver) and outages
     reset/drop single ambiguities, counted per satellite in ``resets``
     (:mod:`gnss.rtk.epoch_slips`); new (satellite, slot) pairs get an ambiguity from
     phase - code;
  4. DD phase and code innovations with the D diag(var) D^T covariance; innovation and
     post-fit tests (|v| > k sigma or > max) reject rows (:mod:`gnss.rtk.rejection`),
     repeated phase rejection resets the ambiguity;
  5. Kalman update, then integer fixing with its validation and hold (:mod:`gnss.rtk.fixing`).
Every epoch with a solution gives one: without double differences (too few satellites per
system, no base data) the rover's SPP, flagged single, with the reason.
The state is the baseline b = rover - base (ECEF), so RTK (known base) and moving-base
(base = its own SPP each epoch) share every line; the solution is rover = base + b.
"""

from __future__ import annotations

import math
import statistics
from collections import Counter

import numpy as np

from gnss.models.antex import ReceiverAntenna, load_antex
from gnss.models.ephemeris import EphemerisStore
from gnss.obs import CLIGHT, Epoch
from gnss.rtk.base_check import BaseGuard
from gnss.rtk.dd import SingleDiff, match
from gnss.rtk.epoch_slips import EpochSlips
from gnss.rtk.fixing import Fixer
from gnss.rtk.glonass import GlonassAr
from gnss.rtk.options import RtkOptions
from gnss.rtk.rejection import NO_DD, RowRejector
from gnss.rtk.rover_rows import RoverRows
from gnss.rtk.slip_record import BackwardSlips, SlipRecord
from gnss.rtk.slipdetect import SlipDetector
from gnss.rtk.state import AmbInfo, FilterState, length_constraint
from gnss.rtk.time_update import VAR_POS_INIT, Ahead, predicted
from gnss.rtk.zd import ZdModel, ZdObs, build_zd, model, slip_flags
from gnss.solution.model import Q_FIX, Q_FLOAT, Q_NONE, Geometry, Solution
from gnss.spp.solver import SppOptions, SppSolver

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
        # a backward run's slips, found by the forward run (gnss.rtk.slip_record), or the
        # detectors'; a forward run of a combined solution records them in slip_record
        self._slips = EpochSlips(self._slip_b)
        self.slip_record: SlipRecord | None = None
        self._base_epoch: Epoch | None = None
        self._base_zd: ZdObs | None = None
        self._after = None   # the deferred rest of the last update (see finish)
        self._ahead: Ahead | None = None   # the next epoch's time update, made ahead
        self._rows = RoverRows(options.systems, options.frequencies, self._slip_r,
                               options.snr_mask_dbhz)
        self._hold = None    # its fix to hold
        self._base_model = None
        self._base_why = ""      # why the current base epoch cannot be used ("" if it can)
        self._reset_keys: set = set()   # ambiguities reset by slips or rejections, not re-made
        self._base_sol: Solution | None = None
        self._t_prev: float | None = None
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
                      "fix_rejected_validation": 0, "length_updates": 0, "restarts": 0,
                      "code_check_resets": 0, "base_jumps": 0, "base_moves": 0,
                      "base_station_changes": 0}
        self.resets: Counter = Counter()   # satellite -> ambiguity resets (slips, rejections)
        self.fixer = Fixer(options, self.glonass, self.stats)
        # the base stream changing station under the solver (gnss.rtk.base_check)
        self._guard = BaseGuard(self.stats, watch=options.mode != "moving-base",
                                from_stream=options.base_pos is None)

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

    def set_doppler_usable(self, rover: bool = True, base: bool = True) -> None:
        """Whether each receiver's Doppler agrees with its phase (``LogData.doppler_usable``):
        a receiver whose Doppler does not gets no Doppler slip test."""
        for ok, det in ((rover, self._slip_r), (base, self._slip_b)):
            if not ok:
                det.disable("doppler", "the log's Doppler disagrees with its carrier phase")

    def use_slips(self, slips: BackwardSlips) -> None:
        """Run backward in time: each epoch's slips are ``slips``' (those the forward run
        found at the next later epoch) instead of this solver's own tests."""
        self._slips.given = slips

    def slip_tests_off(self) -> dict[str, dict[str, str]]:
        """Slip tests switched off per receiver ("rover"/"base"): test -> why."""
        return {w: dict(d.disabled) for w, d in (("rover", self._slip_r), ("base", self._slip_b))
                if d.disabled}

    def _restart(self, pos_ecef: np.ndarray) -> None:
        self.st.init_position(pos_ecef - self._base_xyz, VAR_POS_INIT)
        self.fixer.restart()
        self._reset_keys.clear()
        self._guard.restart = False

    def _drop(self, keys, counter: str) -> None:
        """Reset (remove) ambiguities, counted in ``stats[counter]`` and per satellite."""
        # sorted: ``keys`` is often a set, whose order changes with each process's string
        # hashing, and the per-satellite counts list ties in the order they were first seen
        keys = sorted(k for k in keys if k in self.st.amb)
        if keys:
            self._reset_keys.update(keys)
            self.stats[counter] += len(keys)
            self.resets.update(k[0] for k in keys)
            self.st.remove_ambiguities(keys)

    def set_base_position(self, ecef, station_id: int | None = None) -> None:
        """Known base antenna position ECEF [m] (RTK modes); ignored in moving-base mode.
        ``station_id``: the RTCM station the position was sent for (1005/1006), if known.
        A position that moves by more than 0.5 m (another station on the base stream, whose
        RTCM 1005/1006 came) restarts the filter (:class:`gnss.rtk.base_check.BaseGuard`)."""
        new = np.asarray(ecef, float)
        self._guard.position(self.base_pos, new, station_id)
        self.base_pos = new

    def prefetch_rover(self, epochs: list[Epoch], nav: EphemerisStore) -> None:
        """Prepare the rows of rover epochs that :meth:`update` will be given later
        (post-processing knows them ahead): their satellite states are evaluated in one
        vectorized call instead of one per epoch (:mod:`gnss.rtk.rover_rows`). Results are
        unchanged; epochs never passed to ``update`` are dropped at the next prefetch."""
        self._rows.prefetch(epochs, nav)

    def prepare_rover(self, rover: Epoch, nav: EphemerisStore) -> None:
        """The next :meth:`update`'s rover epoch, ahead (live: while its base epoch is on the
        way): its rows and its slip detection, and with a known base position its time update
        and range model (:mod:`gnss.rtk.time_update`). The update uses them if it gets this
        epoch with these rows and nothing they depend on changed; otherwise the detector is
        put back (:mod:`gnss.rtk.rover_rows`) and the rest made anew."""
        self._rows.prepare(rover, nav)
        self._ahead = self._time_update_ahead(rover)

    def _time_update_ahead(self, rover: Epoch) -> Ahead | None:
        """The time update and rover model of ``rover``'s update where they do not need its
        base epoch (known base position, running filter, no restart, nothing deferred)."""
        opt, st = self.opt, self.st
        if opt.mode == "moving-base" or self.base_pos is None or self._after is not None or \
                opt.ar == "instantaneous" or not st.initialized or self._t_prev is None:
            return None
        dt, rz = rover.time.seconds - self._t_prev, self._rows.prepared[1]
        if abs(dt) > MAX_GAP_S:
            return None
        base_xyz = np.array(self.base_pos, float)   # as _set_base will set it
        x, P = predicted(st, dt, opt, base_xyz)
        rm = model(rz, base_xyz + x[:3], opt.tropo, self._antennas["rover"])
        return Ahead(rover, rz, self._t_prev, st.x, st.P, base_xyz, x, P, rm,
                     self._antennas["rover"])

    def _spp(self, which: str, nav: EphemerisStore, epoch: Epoch) -> Solution:
        attr = "_rover_spp" if which == "rover" else "_base_spp"
        s = getattr(self, attr)
        if s is None or s.store is not nav:
            s = SppSolver(nav, self._spp_opts)
            setattr(self, attr, s)
        return s.solve(epoch)

    def _set_base(self, base_epoch: Epoch, nav: EphemerisStore, rz: ZdObs) -> str:
        """Cache the rows (moved from the rover's ``rz``) and model of a new base epoch; '' or
        why it cannot be used."""
        self._base_epoch = base_epoch
        self._guard.station(base_epoch.station_id)
        self._base_zd = build_zd(base_epoch, nav, self.opt.systems, self.opt.frequencies, rz,
                                 cn0_min=self.opt.snr_mask_dbhz)
        self._slips.base_epoch(base_epoch, self._base_zd, self.slip_record)
        self._base_model = None
        if self.opt.mode == "moving-base":
            sol = self._spp("base", nav, base_epoch)
            self._base_sol = sol
            if not sol.ok:
                return f"no base: no base SPP ({sol.reason})"
            pos = sol.pos
        else:
            if self.base_pos is None:
                return ("no base: no base position yet (none given by --base-pos / "
                        "RtkOptions.base_pos, no RTCM 1005/1006 of the base seen)")
            pos = self.base_pos
        why = self._guard.blocked()
        if why:
            return why
        self._base_xyz = np.array(pos, float)
        bm = self._base_model = model(self._base_zd, self._base_xyz, self.opt.tropo,
                                      self._antennas["base"])
        why = self._guard.judge(self._base_zd.sat, self._base_zd.slot, bm.res_p, bm.los, bm.el)
        if why:
            self._base_model = None
        return why

    # ------------------------------------------------------------------------------------
    def skip_base(self, base: Epoch) -> None:
        """A base epoch not given to :meth:`update` (between two that are): its loss-of-lock
        flags are applied with the next base epoch given (:meth:`EpochSlips.skipped_base`)."""
        self._slips.skipped_base(base)

    def update(self, rover: Epoch, base: Epoch | None, nav: EphemerisStore,
               defer: bool = False) -> Solution:
        """Process one rover epoch with the base epoch matched to it (or None).

        ``defer``: return the solution before the work that only prepares the next epoch
        (the hold of a fix, dropping stale ambiguities); the caller runs it with
        :meth:`finish` once the solution is out (live: after the outputs are written).
        The results are the same bits either way."""
        self.finish()
        sol = self._update(rover, base, nav)
        if not defer:
            self.finish()
        return sol

    def _update(self, rover: Epoch, base: Epoch | None, nav: EphemerisStore) -> Solution:
        opt = self.opt
        if self.stats["epochs"] == 0:
            self._check_antennas()
        self.stats["epochs"] += 1
        ahead, self._ahead = self._ahead, None
        why = ""
        rz = self._rows.rows(rover, nav)
        if base is not None and base is not self._base_epoch:
            why = self._base_why = self._set_base(base, nav, rz)
        elif self._base_epoch is None:
            why = "no base: no base observations yet"
        else:
            rz = self._rows.same_issues(rz, rover, nav, self._base_zd)
        age = rover.time - self._base_epoch.time if self._base_epoch is not None else math.inf
        if not why and self._base_model is None:
            why = self._base_why or "no base: base epoch unusable"
        if not why and abs(age) > opt.max_age_s:
            why = f"no base: age of differential {age:.1f} s > {opt.max_age_s:g} s"
        # Slips seen while no differential solution is possible still count later.
        self._slips.rover_epoch(rover, rz, self._rows, self.slip_record)
        if why:
            return self._single(rover, nav, why, age)
        t = rover.time.seconds
        if opt.ar == "instantaneous" or not self.st.initialized or self._guard.restart or (
                self._t_prev is not None and abs(t - self._t_prev) > MAX_GAP_S):
            sol = self._spp("rover", nav, rover)
            if not sol.ok:
                return self._fail(rover, f"spp: no rover SPP to start the filter from "
                                         f"({sol.reason})", age)
            self._restart(sol.pos)
            ahead = None
        else:
            st = self.st
            if ahead is not None and ahead.valid_for(rover, st, self._t_prev, self._base_xyz):
                st.x, st.P = ahead.x, ahead.P
            else:
                ahead = None
                st.x, st.P = predicted(st, t - self._t_prev, opt, self._base_xyz)
        self._t_prev = t
        for info in self.st.info.values():
            info.outage += 1
        # Slips of either receiver reset that ambiguity only.
        self._drop(self._slips.take() & set(self.st.amb), "slips")
        rm = ahead.model_for(rz, self._antennas["rover"]) if ahead is not None else None
        return self._measure(rover, rz, age, nav, rm=rm)

    # ------------------------------------------------------------------------------------
    def _measure(self, rover: Epoch, rz: ZdObs, age: float, nav: EphemerisStore,
                 restarted: bool = False, rm: ZdModel | None = None) -> Solution:
        """``rm``: the rover model at the predicted position, made ahead (or None)."""
        opt, st = self.opt, self.st
        bz, bm = self._base_zd, self._base_model
        if rm is None:
            rm = model(rz, self._base_xyz + st.x[:3], opt.tropo, self._antennas["rover"])
        sd = match(rz, rm, bz, bm, math.radians(opt.elev_mask_deg), opt.phase_sigma_a_m,
                   opt.phase_sigma_b_m, opt.code_phase_ratio, opt.qzss_as_gps)
        if sd.n < 2:
            return self._single(rover, nav, f"satellites: {sd.n} signals common to rover and "
                                            "base above the mask", age)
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
                info = AmbInfo(codes, sd.lam[i], after_slip=k in self._reset_keys)
                self._reset_keys.discard(k)
                st.add_ambiguity(k, n0, opt.amb_init_sigma_cycles ** 2, info)
            info.half_cycle = half[i]
        cols = np.array([st.amb[k] for k in keys], int)
        rej = RowRejector(st, sd, keys, cols, opt, self.stats)
        H, v, R, m = rej.system()
        if len(v) == 0:
            return self._single(rover, nav, NO_DD, age)
        vp = v[m["n_l"]:m["n_l"] + m["n_p"]]
        if not restarted and len(vp) >= 3 and \
                statistics.median(np.abs(vp).tolist()) > opt.max_innovation_m / 3.0:
            # Most code DDs disagree with the predicted baseline: the filter has lost the
            # rover (long outage, dynamics the model does not follow: a car logged every 5
            # s). The position (and velocity) start again from the SPP, or without one from
            # the prediction with the SPP's uncertainty (the code DDs then place it); the
            # ambiguities stay, their phases judged by the innovation test against the new
            # position. (A full restart, ambiguities dropped, made such a log restart at
            # every epoch and never fix: the simulated M8P drive at 5 s, 233 restarts in
            # 240 epochs, no fix.)
            sol = self._spp("rover", nav, rover)
            self.stats["restarts"] += 1
            pos = sol.pos if sol.ok else self._base_xyz + st.x[:3]
            vel = sol.vel if sol.ok and sol.vel is not None and np.all(np.isfinite(sol.vel)) \
                else None
            st.reseed_position(pos - self._base_xyz, VAR_POS_INIT, vel)
            self.fixer.restart()
            return self._measure(rover, rz, age, nav, restarted=True)
        passed = rej.innovation_test(H, v, R, m)
        if isinstance(passed, str):
            return self._single(rover, nav, passed, age)
        H, v, R, m = rej.update(*passed)
        m["xlin"] = rej.xlin
        if opt.baseline_length_m is not None and \
                length_constraint(st, opt.baseline_length_m, opt.baseline_sigma_m):
            self.stats["length_updates"] += 1
        used = np.zeros(sd.n, bool)
        used[m["rows_l"]] = True
        used[m["refs"]] = True
        for i in np.flatnonzero(used).tolist():
            info = st.info[keys[i]]
            info.outage = 0
            info.lock += 1
            info.rejects = 0
        sol = self._solution(rover, sd, used, m, age)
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
        self._after = self._maintain
        return sol

    def _maintain(self) -> None:
        """What an epoch changes only for the next one, after its solution: the hold of its
        fix, and the ambiguities rejected on 2 consecutive epochs or missing too long."""
        st = self.st
        if self._hold is not None:
            self.fixer.hold(st, self._hold)
            self._hold = None
        self._drop([k for k, inf in st.info.items() if inf.rejects >= 2], "amb_resets")
        st.remove_ambiguities([k for k, inf in st.info.items()
                               if inf.outage > self.opt.max_outage_epochs])

    def finish(self) -> None:
        """Complete the last :meth:`update` made with ``defer=True`` (nothing otherwise; the
        next update does it first if it was not called)."""
        after, self._after = self._after, None
        if after is not None:
            after()

    # ------------------------------------------------------------------------------------
    def _solution(self, rover: Epoch, sd: SingleDiff, used: np.ndarray, m: dict,
                  age: float) -> Solution:
        st = self.st
        sol = Solution(time=rover.time, age_s=float(age))
        sol.base_pos = self._base_xyz.copy()
        out = self.fixer.step(st, sd, used, m, rover.time.seconds)
        self._hold = out.hold_args
        sol.status = Q_FIX if out.fixed else Q_FLOAT
        sol.ratio, sol.quality, sol.reason = out.ratio, out.quality, out.reason
        x, P = out.x, out.P
        if out.reset_all:
            # A fix (and what was held before it) contradicts the code: every ambiguity and
            # the position go back to the code's uncertainty, so none of it survives.
            self.stats["code_check_resets"] += 1
            self._drop(list(st.amb), "amb_resets")
            self._restart(self._base_xyz + st.x[:3])
            x, P = st.x, st.P
        sol.pos = self._base_xyz + x[:3]
        sol.cov = P[:3, :3].copy()
        if st.npos == 6:
            sol.vel = x[3:6].copy()
            sol.vel_cov = P[3:6, 3:6].copy()
        used_sats = sd.sat[used]
        sats = sorted(set(used_sats.tolist()))
        sol.sats = tuple(sats)
        sol.ns = len(sats)
        # the geometry of the satellites used, for NMEA GGA's HDOP (99.9 without it, which an
        # autopilot fed our NMEA refuses): kept, its DOP computed only when asked (~0.1 ms)
        sol.geometry = Geometry(sd.los[used], used_sats)
        return sol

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
            sol.reason = f"{why}; no rover SPP either ({sol.reason})"
        return sol

    def _fail(self, rover: Epoch, why: str, age: float) -> Solution:
        self.stats["none"] += 1
        return Solution(time=rover.time, status=Q_NONE, reason=why,
                        age_s=float(age) if math.isfinite(age) else 0.0)
