"""Options of the RTK / moving-baseline filter, readable from a TOML file.

Defaults follow RTKLIB demo5's rnx2rtkp defaults where a choice had to be made (15 deg mask,
ratio 3, fix-and-hold, a = b = 3 mm phase sigma, code/phase error ratio 300).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, replace

from gnss.option_checks import (ELEVATION_MASK, Range, at_least, check_fields, positive, read_toml, show,
                                table_options)
from gnss.rtk.glonass import GLONASS_AR_MODES

MODES = ("kinematic", "static", "moving-base")
# post-processing's direction (RTKLIB's pos1-soltype): the filter forward in time, backward,
# or both combined epoch by epoch (gnss.rtk.combine)
SOLUTIONS = ("forward", "backward", "combined")
AR_MODES = ("continuous", "instantaneous", "fix-and-hold", "off")
# An ECEF antenna position is this far from the Earth's centre [m] (the geoid lies 6357-6378
# km out; the Dead Sea shore to a high mountain or a drone's flight adds or removes ~10 km).
EARTH_RADIUS_RANGE_M = (6.34e6, 6.40e6)

# Ranges and choices of the options (gnss.option_checks; the types come from the annotations).
RANGES = {
    "mode": Range(choices=MODES), "solution": Range(choices=SOLUTIONS), "ar": Range(choices=AR_MODES),
    "glonass_ar": Range(choices=GLONASS_AR_MODES),
    "baseline_length_m": positive("m"), "baseline_sigma_m": positive("m"), "frequencies": Range(1, 3),
    "elev_mask_deg": ELEVATION_MASK, "ar_elev_mask_deg": ELEVATION_MASK,
    "snr_mask_dbhz": Range(0.0, 60.0, unit="dB-Hz"),
    "phase_sigma_a_m": Range(0.0, 1.0, unit="m"), "phase_sigma_b_m": Range(0.0, 1.0, unit="m"),
    "code_phase_ratio": at_least(1.0), "ratio": at_least(1.0), "min_success": Range(0.0, 1.0),
    "min_fix_ambiguities": at_least(1), "min_lock_epochs": at_least(0), "min_fix_sats": at_least(2),
    "first_fix_min_ambiguities": at_least(1), "first_fix_ratio": at_least(1.0),
    "first_fix_success": Range(0.0, 1.0),
    "min_hold_sats": at_least(2), "hold_after": at_least(0), "hold_sigma_cycles": positive("cycles"),
    "max_age_s": positive("s"), "max_outage_epochs": at_least(0), "slip_gf_m": positive("m"),
    "slip_doppler_cycles": at_least(0.0, "cycles"), "reject_sigma": positive(), "max_innovation_m": positive("m"),
    "accel_h_mps2": at_least(0.0, "m/s^2"), "accel_v_mps2": at_least(0.0, "m/s^2"),
    "amb_init_sigma_cycles": positive("cycles"), "amb_process_noise": at_least(0.0),
    "fix_float_sigma": positive(), "jump_sigma": positive(), "jump_min_m": at_least(0.0, "m"),
    "jump_confirm": at_least(0), "code_check_sigma": at_least(0.0), "code_check_min_m": at_least(0.0, "m"),
    "code_check_tau_s": positive("s"),
}


def base_pos_problem(pos) -> str:
    """'' for a plausible ECEF antenna position [m] (3 finite values near the Earth's surface)."""
    try:
        bp = tuple(float(v) for v in pos)
    except (TypeError, ValueError):
        return "expected 3 ECEF values [m]"
    if len(bp) != 3 or not all(math.isfinite(v) for v in bp):
        return "expected 3 finite ECEF values [m]"
    r = math.sqrt(sum(v * v for v in bp))
    lo, hi = EARTH_RADIUS_RANGE_M
    if not lo <= r <= hi:
        return (f"{r / 1e3:.1f} km from the Earth's centre; an antenna on the Earth is "
                f"{lo / 1e3:.0f}-{hi / 1e3:.0f} km from it (ECEF X Y Z in metres)")
    return ""


@dataclass(frozen=True)
class RtkOptions:
    """Options of :class:`gnss.rtk.RtkSolver`.

    mode: "kinematic" (rover moves; base at a known position), "static" (rover still: no
        process noise on the position), "moving-base" (base position is the base's own SPP
        each epoch; the output is the relative vector rover - base).
    base_pos: ECEF [m] of the base antenna; None = the 1005/1006 position of the base log.
    baseline_length_m: known antenna separation [m] (moving-base), applied as a
        pseudo-measurement with sigma ``baseline_sigma_m``; None = unconstrained.
    systems: constellation letters used. frequencies: carrier bands per system (1-3; slot 1 =
        L1/E1/B1I, 2 = L2/E5b/B2I, 3 = L5/E5a/B3I).
    elev_mask_deg: elevation mask [deg]; ar_elev_mask_deg: mask for ambiguities that are fixed.
    snr_mask_dbhz: signals of either receiver weaker than this C/N0 [dB-Hz] are not used
        (0: all; RTKLIB's pos1-snrmask_r/_b with one value for every band and elevation, as
        rtklibexplorer's u-blox configurations use it, e.g. 35). A signal whose log gives no
        C/N0 (RINEX without S observations) is used: there is nothing to judge.
    phase_sigma_a_m, phase_sigma_b_m: zero-difference phase sigma a + b/sin(el) model [m]
        (variance a^2 + b^2/sin^2 el, RTKLIB's); code_phase_ratio: code sigma / phase sigma.
    tropo: Saastamoinen troposphere in both receivers' models (matters for height
        differences). qzss_as_gps: difference QZSS against the GPS reference (RTKLIB does);
        off by default because on STR24/STR17 (Trimble vs Septentrio) it biased the fixed
        solution by ~4 mm (a GPS-QZSS inter-system phase bias between the receivers).
    ar: "continuous" (fix each epoch, no feedback), "instantaneous" (every epoch from scratch),
        "fix-and-hold" (validated fixes fed back as tight constraints), "off" (float only).
    ratio: ratio-test threshold; ratio_adaptive: demo5's threshold that varies with the number
        of ambiguities; min_success: bootstrapped success-rate gate; min_fix_ambiguities.
    glonass_ar: whether GLONASS (FDMA) ambiguities enter AR. Their double differences carry
        the receivers' inter-channel biases, which differ between receiver makes by up to
        centimetres per channel step. "auto" (default): on from the start when both logs name
        the same receiver type (RTCM 1033, RINEX REC # / TYPE / VERS); otherwise on once the
        biases are calibrated from the data (with the other systems fixed, a bias linear in
        the channel leaves every GLONASS DD within 0.05 cycle of an integer for 10 epochs;
        :mod:`gnss.rtk.glonass`), then fixed with the bias removed. "on": the biases are taken
        to cancel (same make and firmware; RTKLIB's gloarmode=on). "off": float.
    min_lock_epochs: epochs an ambiguity must be tracked before it enters AR (RTKLIB's
        arlockcnt, default 0 as there). ar_elev_mask_deg: RTKLIB's arelmask.
    min_fix_sats: fewest satellites (references included) in an ambiguity set that may be
        fixed (RTKLIB minfixsats, 4 there); min_hold_sats: fewest for the fix-and-hold feedback
        (minholdsats, 5 there). One more than RTKLIB each: with 4 satellites a wrong integer
        set can fit the phases exactly (no redundancy) and holding it is fatal.
    first_fix_min_ambiguities, first_fix_ratio, first_fix_success: a fix that starts a run
        (the previous epoch was not fixed; every fix of ar "instantaneous") needs at least
        this many fixed DD ambiguities, a ratio of at least max(first_fix_ratio, ratio) and
        a bootstrapped success rate of at least max(first_fix_success, min_success); fixes
        that continue a run need only min_fix_ambiguities, ratio and min_success, because
        the jump test checks them against the previous fix. A run's first fix has no such
        check, and single-frequency logs give weak sets: on two walking u-blox M8P pairs (L1
        GPS+GLONASS) first fixes of 5 ambiguities at ratio 5.1, 6 at 4.4 and 7 at 3.7 were
        0.9-8.6 m wrong and then held, while the correct first fixes on those pairs and a
        static one had 8 or more ambiguities but one (5, at ratio 318). The success part:
        with a static M8P pair's base thinned to one epoch in 5 / 10 s, 14 / 63 fixed epochs
        were ~1 m wrong without it, 3 / 0 with it.
    hold_after: consecutive validated fixes before fix-and-hold starts feeding back (RTKLIB's
        arminfix); hold_sigma_cycles: sigma of the hold constraint.
    fix_float_sigma: a fix whose position lies beyond this Mahalanobis distance from the
        float one (3 dof, in the covariance of their difference) is rejected.
    jump_sigma, jump_min_m: between consecutive fixes the fixed-minus-float offset may move
        by jump_sigma sigma + jump_min_m [m] at most; after a jump, jump_confirm more fixes
        must agree before one is output.
    code_check_sigma, code_check_min_m, code_check_tau_s: the code double differences around
        the fixed solutions, accumulated with correlation time tau [s]: a correction beyond
        sigma (chi, 3 dof) and longer than min_m [m] rejects the fix and resets every
        ambiguity (it also catches a held wrong fix). code_check_sigma 0 disables it.
    rover_receiver, base_receiver: receiver types (e.g. "u-blox NEO-M8P-2 HPG 1.40") when a
        log names none (RTCM 1033, RINEX REC # / TYPE, UBX MON-VER) or names it wrongly; used
        by glonass_ar "auto" (the same type on both sides fixes GLONASS at once).
    max_age_s: largest differential age (rover time - base time) [s] used.
    max_outage_epochs: epochs a satellite may be missing before its ambiguity is dropped.
    solution: post-processing only (:func:`gnss.rtk.post_process`; RTKLIB's pos1-soltype):
        "forward" (the filter in time order, as in real time), "backward" (in reverse), or
        "combined" (both, each epoch's two solutions combined as RTKLIB's: a fix where one
        direction fixed, the smoothed position where both fixed alike, float where their
        fixes disagree beyond 4 sigma). Not in moving-base mode.
    slip_gf_m: geometry-free jump [m] taken as a slip; slip_doppler_cycles: phase vs.
        Doppler-predicted change [cycles] taken as a slip (0 disables; 5 leaves room for
        the trapezoidal Doppler integration under ~10 m/s^3 jerk over 1 s).
    reject_sigma: innovations beyond this many sigma are rejected; max_innovation_m: and
        beyond this absolute value [m]; phase rejected on 2 consecutive epochs resets it.
    accel_h_mps2, accel_v_mps2: process noise (acceleration) for the kinematic velocity
        model; dynamics False = position re-estimated every epoch (white noise, 30 m sigma).
    amb_init_sigma_cycles: sigma of a new ambiguity; amb_process_noise: cycles/sqrt(s).
    antex_path: ANTEX file (e.g. IGS igs20.atx) of receiver antenna phase-centre offsets and
        variations, applied to both receivers' range models (positions are then antenna
        reference points); None = no antenna model. rover_antenna, base_antenna: antenna
        type + radome as in the file (``"LEIAR25.R3 NONE"``); None = the log's descriptor
        (RTCM 1008/1033, RINEX ANT # / TYPE). Both need ``antex_path``.
    """

    mode: str = "kinematic"
    base_pos: tuple[float, float, float] | None = None
    baseline_length_m: float | None = None
    baseline_sigma_m: float = 0.001
    systems: str = "GRECJ"
    frequencies: int = 2
    elev_mask_deg: float = 15.0
    ar_elev_mask_deg: float = 15.0
    snr_mask_dbhz: float = 0.0
    phase_sigma_a_m: float = 0.003
    phase_sigma_b_m: float = 0.003
    code_phase_ratio: float = 300.0
    tropo: bool = True
    qzss_as_gps: bool = False
    ar: str = "fix-and-hold"
    ratio: float = 3.0
    ratio_adaptive: bool = False
    min_success: float = 0.999
    glonass_ar: str = "auto"
    min_fix_ambiguities: int = 4
    partial_ar: bool = True
    min_lock_epochs: int = 0
    min_fix_sats: int = 5
    min_hold_sats: int = 6
    first_fix_min_ambiguities: int = 6
    first_fix_ratio: float = 5.0
    first_fix_success: float = 0.9999
    hold_after: int = 5
    hold_sigma_cycles: float = 0.03
    fix_float_sigma: float = 4.0
    jump_sigma: float = 4.0
    jump_min_m: float = 0.05
    jump_confirm: int = 2
    code_check_sigma: float = 5.0
    code_check_min_m: float = 0.5
    code_check_tau_s: float = 30.0
    max_age_s: float = 30.0
    max_outage_epochs: int = 5
    solution: str = "forward"
    slip_gf_m: float = 0.05
    slip_doppler_cycles: float = 5.0
    reject_sigma: float = 5.0
    max_innovation_m: float = 30.0
    dynamics: bool = True
    accel_h_mps2: float = 3.0
    accel_v_mps2: float = 1.0
    amb_init_sigma_cycles: float = 30.0
    amb_process_noise: float = 1e-4
    antex_path: str | None = None
    rover_antenna: str | None = None
    base_antenna: str | None = None
    rover_receiver: str | None = None
    base_receiver: str | None = None

    def __post_init__(self) -> None:
        if isinstance(self.antex_path, os.PathLike):
            object.__setattr__(self, "antex_path", os.fspath(self.antex_path))
        check_fields(self, RANGES)
        bad = set(self.systems) - set("GRECJ")
        if bad or not self.systems:
            raise ValueError(f"systems {self.systems!r}: letters from GRECJ")
        if self.solution != "forward" and self.mode == "moving-base":
            raise ValueError(f"solution {self.solution!r}: moving-base mode is solved forward "
                             "only")
        if self.phase_sigma_a_m + self.phase_sigma_b_m <= 0:
            raise ValueError("phase_sigma_a_m and phase_sigma_b_m are both 0: the phase would have no noise")
        if self.base_pos is not None:
            why = base_pos_problem(self.base_pos)
            if why:
                raise ValueError(f"base_pos {self.base_pos!r}: {why}")
            object.__setattr__(self, "base_pos", tuple(float(v) for v in self.base_pos))
        for name in ("rover_antenna", "base_antenna"):
            v = getattr(self, name)
            if v is not None and (not isinstance(v, str) or not v.strip()):
                raise ValueError(f"{name} {v!r}: expected an antenna type name")
            if v is not None and self.antex_path is None:
                raise ValueError(f"{name} {v!r} given without antex_path (the ANTEX file "
                                 "holding its phase-centre model)")

    def with_(self, **kw) -> "RtkOptions":
        return replace(self, **kw)

    def start_rule(self) -> tuple[int, float, float]:
        """(ambiguities, ratio, success rate) a fix that starts a run needs: each the larger of
        the first_fix_* value and the one every fix needs (the gate and the .pos header)."""
        return (self.first_fix_min_ambiguities, max(self.first_fix_ratio, self.ratio),
                max(self.first_fix_success, self.min_success))


def rtk_table(doc: dict, path) -> dict:
    """The RTK options table of a parsed config: ``[rtk]``, else the top level without the
    tables of other tools (``[spp]``)."""
    for name in ("rtk", "spp"):
        if not isinstance(doc.get(name, {}), dict):
            raise ValueError(f"{path}: [{name}] must be a table")
    table = doc.get("rtk", {k: v for k, v in doc.items() if k != "spp"})
    return table


def load_options(path: str | os.PathLike, base: RtkOptions | None = None) -> RtkOptions:
    """Options from a TOML file: keys are :class:`RtkOptions` field names, at the top level or
    in an ``[rtk]`` table (dashes allowed for underscores). ValueError naming the file, the key
    and the value for an unknown key or a value of the wrong type or range (``ratio = "three"``,
    ``elev_mask_deg = 95``, ``base_pos = [0, 0, 0]``), and for a file that is not TOML text."""
    return options_from_table(rtk_table(read_toml(path), path), path, base)


def options_from_table(table: dict, path, base: RtkOptions | None = None) -> RtkOptions:
    """RtkOptions from one parsed TOML table of ``path`` (see :func:`load_options`)."""
    kw = table_options(RtkOptions, table, RANGES, str(path))
    if "base_pos" in kw:
        why = base_pos_problem(kw["base_pos"])
        if why:
            raise ValueError(f"{path}: key 'base_pos' = {show(kw['base_pos'])}: {why}")
    try:
        return replace(base or RtkOptions(), **kw)
    except (TypeError, ValueError) as e:
        raise ValueError(f"{path}: {e}") from None
