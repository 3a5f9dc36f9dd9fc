"""The command-line options of ``coopland post`` checked against each other and the mode before
anything is read: every value range-checked with the option named (gnss.option_checks), and
every option either honoured by the mode or refused with a message saying which modes use it
(a silently ignored option is a result the user did not ask for). ``coopland live`` uses the
same checks for the options it shares."""

from __future__ import annotations

RTK_MODES = ("kinematic", "static", "moving-base")
SYSTEM_LETTERS = "GRECJ"
# options only the single-point modes use, with their defaults (the value when not given)
SPP_ONLY = {"iono": ("--iono", None), "no_smoothing": ("--no-smoothing", False)}
# options only the RTK modes use
RTK_ONLY = {"base_llh": ("--base-llh", None), "base_pos": ("--base-pos", None), "ar": ("--ar", None), "ratio": ("--ratio", None),
            "glonass_ar": ("--glonass-ar", None), "enu": ("--enu", False),
            "baseline_length": ("--baseline-length", None), "max_age": ("--max-age", None),
            "snr_mask": ("--snr-mask", None),
            "atx": ("--atx", None), "rover_antenna": ("--rover-antenna", None),
            "base_antenna": ("--base-antenna", None), "rover_receiver": ("--rover-receiver", None),
            "base_receiver": ("--base-receiver", None), "solution": ("--solution", None)}
# numeric options and the RtkOptions field whose range they take
RTK_VALUES = {"ratio": ("--ratio", "ratio"), "max_age": ("--max-age", "max_age_s"),
              "snr_mask": ("--snr-mask", "snr_mask_dbhz"),
              "baseline_length": ("--baseline-length", "baseline_length_m")}


def parse_systems(text: str) -> str:
    """``--systems G,R,E``: the letters as one string ("GRE"); ValueError naming the option
    for anything but comma-separated letters of SYSTEM_LETTERS."""
    letters = [s.strip().upper() for s in text.split(",") if s.strip()]
    bad = [s for s in letters if len(s) != 1 or s not in SYSTEM_LETTERS]
    if bad or not letters:
        raise ValueError(f"--systems {text!r}: expected comma-separated letters from "
                         f"{','.join(SYSTEM_LETTERS)}")
    return "".join(letters)


def spp_options(args, cfg):
    """SppOptions of the single-point modes: the options file's (``cfg``, a read
    gnss.config.Config, or the defaults), then the command line (--systems, --elev-mask,
    --iono, --no-smoothing)."""
    from dataclasses import replace

    from gnss.spp.solver import SppOptions

    kw = {}
    if getattr(args, "systems", None):
        kw["systems"] = parse_systems(args.systems)
    if getattr(args, "elev_mask", None) is not None:
        kw["elev_mask_deg"] = args.elev_mask
    if getattr(args, "iono", None) is not None:
        kw["iono"] = args.iono
    if getattr(args, "no_smoothing", False):
        kw["smoothing"] = False
    return replace(cfg.spp if cfg is not None else SppOptions(), **kw)


def _given(args, name: str, default) -> bool:
    return getattr(args, name, default) != default


def check_values(args) -> None:
    """ValueError "--option value: why" for an out-of-range number (any mode)."""
    # imported here: this module is part of every command's light registration
    from gnss.option_checks import ELEVATION_MASK, value_problem
    from gnss.rtk.options import RANGES, RtkOptions, base_pos_problem

    em = getattr(args, "elev_mask", None)
    if em is not None:
        why = ELEVATION_MASK.problem(em) if em == em else "must be a finite number"
        if why:
            raise ValueError(f"--elev-mask {em:g}: {why}")
    for name, (flag, field) in RTK_VALUES.items():
        v = getattr(args, name, None)
        if v is not None:
            why = value_problem(RtkOptions, field, v, RANGES)
            if why:
                raise ValueError(f"{flag} {v:g}: {why}")
    base_llh_to_ecef(args)
    bp = getattr(args, "base_pos", None)
    if bp is not None:
        why = base_pos_problem(bp)
        if why:
            raise ValueError(f"--base-pos {' '.join(f'{v:g}' for v in bp)}: {why}")


def base_llh_to_ecef(args) -> None:
    """``--base-llh LAT LON HGT`` (WGS84 deg, deg, m) as ``args.base_pos`` (ECEF m), which every
    later step reads; ValueError naming the option for values off the Earth or for both
    forms given."""
    llh = getattr(args, "base_llh", None)
    if llh is None:
        return
    import math

    text = " ".join(f"{v:g}" for v in llh)
    given = getattr(args, "base_pos", None)
    if given is not None and getattr(args, "base_pos_from_llh", None) != tuple(given):
        raise ValueError(f"--base-pos and --base-llh {text}: give the base position once")
    lat, lon, h = llh
    if not all(math.isfinite(v) for v in llh):
        raise ValueError(f"--base-llh {text}: expected finite numbers")
    if not -90.0 <= lat <= 90.0:
        raise ValueError(f"--base-llh {text}: latitude must be in [-90, 90] deg")
    if not -180.0 <= lon <= 360.0:
        raise ValueError(f"--base-llh {text}: longitude must be in [-180, 360] deg")
    if not -1000.0 <= h <= 100000.0:
        raise ValueError(f"--base-llh {text}: height must be in [-1000, 100000] m above the ellipsoid")
    from gnss.geodesy import geodetic_to_ecef

    xyz = tuple(float(v) for v in geodetic_to_ecef([math.radians(lat), math.radians(lon), h]))
    args.base_pos = list(xyz)
    args.base_pos_from_llh = xyz   # the checks run more than once (a batch job's, then its run's)


def check_mode_options(args) -> None:
    """ValueError for an option the chosen mode would not use."""
    mode = args.mode
    rtk = mode in RTK_MODES
    if rtk:
        for name, (flag, default) in SPP_ONLY.items():
            if _given(args, name, default):
                raise ValueError(f"{flag} applies to --mode single and baseline (single-point positioning); "
                                 f"--mode {mode} differences the carrier phases of both receivers "
                                 "(the ionosphere and the code noise cancel or are estimated): leave it out")
        fmt = getattr(args, "pos_format", None)
        if getattr(args, "enu", False) and fmt not in (None, "enu"):
            raise ValueError(f"--enu and --pos-format {fmt} contradict each other: give one")
        return
    for name, (flag, default) in RTK_ONLY.items():
        if _given(args, name, default):
            hint = " (in --mode baseline the output is ENU already: --pos-format enu)" if name == "enu" else ""
            raise ValueError(f"{flag} applies to the RTK modes ({', '.join(RTK_MODES)}), not to "
                             f"--mode {mode}{hint}")


def check_post_args(args) -> None:
    """All checks of a ``coopland post`` command line (mode already resolved)."""
    check_values(args)
    check_mode_options(args)


def config_notes(cfg, mode: str) -> list[str]:
    """What of an options file the mode leaves aside (said on stderr, not silently dropped)."""
    if cfg is None:
        return []
    if mode in RTK_MODES:
        keys = cfg.spp_table_keys
        return [f"{cfg.path}: [spp] {', '.join(keys)} applies to --mode single/baseline only: not used"] if keys \
            else []
    keys = cfg.rtk_only_keys
    return [f"{cfg.path}: {', '.join(keys)} applies to the RTK modes only: not used by --mode {mode}"] if keys else []


GEOID_HELP = ("geoid grid for the NMEA altitude above mean sea level: a .gtx (PROJ, e.g. "
              "/usr/share/proj/egm96_15.gtx of Debian's proj-data) or GeographicLib .pgm file; "
              "auto (default: COOPLAND_GEOID, else found in PROJ's and GeographicLib's data "
              "directories) or none (ellipsoidal height, separation 0)")


def nmea_geoid(spec: str | None, warn) -> object:
    """The :class:`gnss.models.geoid.GeoidGrid` of ``--geoid`` for the NMEA outputs, or None;
    ``warn(text)`` is told when ``auto`` found none. ValueError naming a given file that
    cannot be read."""
    import os

    from gnss.models.geoid import NO_GEOID_HINT, resolve_geoid

    try:
        grid = resolve_geoid(spec)
    except (ValueError, OSError) as e:
        raise ValueError(f"--geoid: {e}") from None
    if grid is None and spec in (None, "auto") and os.environ.get("COOPLAND_GEOID") != "none":
        warn(NO_GEOID_HINT)
    return grid
