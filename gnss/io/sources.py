"""Observation sources in one log, and whether each source's Doppler agrees with its phase.

A receiver log may hold the same receiver's observations more than once: a u-blox base logs
its UBX RXM-RAWX next to the RTCM3 MSM7 it sends to the rover, a reference station sends MSM
beside legacy 1004/1012. Each is a *source* (protocol family + RTCM station): its phases carry
their own integer offsets and its Doppler its own sign convention, so epochs of two sources
must never follow each other in one stream (every switch looks like a cycle slip on every
satellite). :func:`separate` keeps them apart, picks the richest (most phase observations;
near ties go to the lossless format: RAWX, then MSM7 .. MSM4, then legacy) and reports the
others.

Doppler check: over consecutive epochs of a source, the phase change of each signal must
match minus the mean Doppler times the interval (RINEX/UBX convention: positive Doppler =
approaching = phase decreasing). A source whose Doppler has the sign of the phase rate instead
(an RTCM MSM phase-range rate read, or written, with the wrong sign) or that does not agree at
all is reported, and the RTK slip test must not use its Doppler.
"""

from __future__ import annotations

import math
import statistics
from dataclasses import dataclass

from gnss.io.events import Problem
from gnss.obs import CLIGHT, LLI_SLIP, Epoch, carrier_frequency
from gnss.time import GPSTime

# Lower is more precise/lossless: near ties of richness go to the lowest rank.
_RANK = {"UBX RXM-RAWX": 0, "RINEX": 1, "simulated": 1, "RTCM MSM": 2, "RTCM legacy": 3}
RICHNESS_TIE = 0.02      # sources within 2 % of the richest count as equally rich
DOPPLER_TOL_M = 1.0      # |phase change + Doppler x dt| after the common mode [m] (~5 L1 cycles)
DOPPLER_MIN_CHECKS = 20  # fewer checks: no verdict
DOPPLER_OK = 0.8         # fraction agreeing for "ok"
DOPPLER_OPPOSITE = 0.5   # fraction agreeing with the sign reversed for "opposite sign"
MAX_CHECK_PAIRS = 600    # epoch pairs examined per source (spread over the log)


@dataclass
class DopplerCheck:
    """Phase change vs. Doppler over ``checks`` signal intervals: ``agree`` within
    DOPPLER_TOL_M, ``opposite`` agreeing only with the Doppler's sign reversed. ``verdict``:
    "ok", "opposite sign", "inconsistent", "none" (no Doppler) or "too few" (checks)."""

    checks: int = 0
    agree: int = 0
    opposite: int = 0
    verdict: str = "none"

    @property
    def usable(self) -> bool:
        """False when the Doppler is known to disagree with the phase (a slip test must not
        use it); True otherwise (agrees, too few checks, or no Doppler to use anyway)."""
        return self.verdict not in ("opposite sign", "inconsistent")


@dataclass
class SourceReport:
    """One observation source of a log: ``name`` (protocol family, RTCM station), epochs,
    phase observations, first/last epoch (GPST ISO), ``used`` (the one whose epochs the log
    hands on), and its :class:`DopplerCheck`."""

    name: str
    epochs: int
    phases: int
    first: str
    last: str
    used: bool
    doppler: DopplerCheck
    formats: tuple[str, ...] = ()

    def to_dict(self) -> dict:
        return {"name": self.name, "epochs": self.epochs, "phases": self.phases,
                "first_epoch": self.first, "last_epoch": self.last, "used": self.used,
                "formats": list(self.formats),
                "doppler": {"verdict": self.doppler.verdict, "checks": self.doppler.checks,
                            "agree": self.doppler.agree, "opposite": self.doppler.opposite}}


def source_family(epoch: Epoch) -> str:
    """Protocol family of an epoch's ``source``: "UBX RXM-RAWX", "RTCM MSM", "RTCM legacy",
    "RINEX", "simulated", or the source string itself."""
    src = epoch.source or "unknown"
    if src.startswith("RTCM MSM"):
        return "RTCM MSM"
    if src.startswith("RTCM 10"):
        return "RTCM legacy"
    return src


def source_key(epoch: Epoch) -> str:
    """The source an epoch belongs to: its family, plus the RTCM station where there is one."""
    fam = source_family(epoch)
    if fam.startswith("RTCM") and epoch.station_id is not None:
        return f"{fam} station {epoch.station_id}"
    return fam


TAKEOVER = 3   # epochs another RTCM station of the family sends, the current one none, to take over


def _family(key: str) -> str:
    return key.split(" station ")[0]


class StationFollower:
    """Which RTCM station of one source family a stream's epochs are taken from, epoch by
    epoch: the first; another station takes over once it has sent :data:`TAKEOVER` epochs
    in a row with none of the current one's between them. An NTRIP mount that serves the
    nearest station of a network switches so (the base stream goes on as another
    receiver), while a stream that interleaves two stations' epochs keeps the first. The
    newcomer's epochs before it took over are not passed (``dropped``)."""

    def __init__(self, key: str) -> None:
        self.key = key
        self.changes: list[tuple[str, str, float]] = []   # (from, to, GPST [s] of the first passed)
        self.dropped = 0
        self._cand: str | None = None
        self._n = 0

    def feed(self, key: str, t: float) -> bool:
        """Whether an epoch of source ``key`` (same family) at GPST ``t`` [s] is passed."""
        if key == self.key:
            self._cand, self._n = None, 0
            return True
        if key != self._cand:
            self._cand, self._n = key, 0
        self._n += 1
        if self._n < TAKEOVER:
            self.dropped += 1
            return False
        self.changes.append((self.key, key, t))
        self.key, self._cand, self._n = key, None, 0
        return True


def _phases(epochs: list[Epoch]) -> int:
    return sum(1 for ep in epochs for so in ep.sats.values() for sig in so.signals.values()
               if math.isfinite(sig.cp) and sig.cp != 0.0)


def doppler_check(epochs: list[Epoch]) -> DopplerCheck:
    """Compare each signal's phase change between consecutive epochs (at most 10 s apart, no
    slip flagged) with its mean Doppler times the interval, in metres after removing the
    epoch's median (receiver clock jumps move every phase alike)."""
    out = DopplerCheck()
    pairs = [(a, b) for a, b in zip(epochs, epochs[1:]) if 0.0 < b.time - a.time <= 10.0]
    if len(pairs) > MAX_CHECK_PAIRS:
        step = len(pairs) / MAX_CHECK_PAIRS
        pairs = [pairs[int(k * step)] for k in range(MAX_CHECK_PAIRS)]
    any_doppler = False
    for a, b in pairs:
        dt = b.time - a.time
        ok_dev, flip_dev = [], []
        for sat, sb in b.sats.items():
            sa = a.sats.get(sat)
            if sa is None:
                continue
            for code, s2 in sb.signals.items():
                s1 = sa.signals.get(code)
                if s1 is None or s2.lli & LLI_SLIP:
                    continue
                if not (math.isfinite(s1.dop) and math.isfinite(s2.dop)):
                    continue
                any_doppler = True
                if not (math.isfinite(s1.cp) and math.isfinite(s2.cp) and s1.cp and s2.cp):
                    continue
                f = carrier_frequency(sat, code, sb.glo_fcn if sb.glo_fcn is not None
                                      else sa.glo_fcn)
                if not math.isfinite(f):
                    continue
                lam = CLIGHT / f
                dcp = s2.cp - s1.cp
                dd = 0.5 * (s1.dop + s2.dop) * dt
                ok_dev.append(lam * (dcp + dd))
                flip_dev.append(lam * (dcp - dd))
        if len(ok_dev) < 3:
            continue
        m_ok = statistics.median(ok_dev)
        m_flip = statistics.median(flip_dev)
        for e_ok, e_flip in zip(ok_dev, flip_dev):
            out.checks += 1
            if abs(e_ok - m_ok) <= DOPPLER_TOL_M:
                out.agree += 1
            elif abs(e_flip - m_flip) <= DOPPLER_TOL_M:
                out.opposite += 1
    if not any_doppler:
        out.verdict = "none"
    elif out.checks < DOPPLER_MIN_CHECKS:
        out.verdict = "too few"
    elif out.agree >= DOPPLER_OK * out.checks:
        out.verdict = "ok"
    elif out.opposite >= DOPPLER_OPPOSITE * out.checks:
        out.verdict = "opposite sign"
    else:
        out.verdict = "inconsistent"
    return out


def separate(epochs: list[Epoch]) -> tuple[list[Epoch], list[SourceReport],
                                           dict[str, list[Epoch]], list[Problem]]:
    """Split ``epochs`` by :func:`source_key`. Returns the richest source's epochs (time
    order), a report per source (the used one first), every source's epochs by name, and the
    problems to report (more than one source; a source whose Doppler disagrees with its
    phase). Problems carry offset -1: they concern the log, not one frame."""
    groups: dict[str, list[Epoch]] = {}
    for ep in epochs:
        groups.setdefault(source_key(ep), []).append(ep)
    if not groups:
        return [], [], {}, []
    for g in groups.values():
        g.sort(key=lambda e: e.time.seconds)
    phases = {k: _phases(v) for k, v in groups.items()}
    top = max(phases.values())
    near = [k for k in groups if phases[k] >= (1.0 - RICHNESS_TIE) * top]
    used = min(near, key=lambda k: (_RANK.get(k.split(" station ")[0], 9), -phases[k], k))
    reports = []
    for k in sorted(groups, key=lambda k: (k != used, -phases[k], k)):
        g = groups[k]
        fmts = tuple(sorted({e.source for e in g}))
        reports.append(SourceReport(k, len(g), phases[k], g[0].time.iso(), g[-1].time.iso(),
                                    k == used, doppler_check(g), fmts))
    problems: list[Problem] = []
    chain = _station_chain(used, groups)
    if chain is not None:
        epochs_used, follower = chain
        steps = ", then ".join(f"station {b.split(' station ')[1]} from {GPSTime.from_seconds(t).iso()}"
                               for _, b, t in follower.changes)
        problems.append(Problem(-1, f"the stream changed RTCM station: {follower.changes[0][0]} "
                                    f"first, then {steps}; {follower.dropped} epochs of a newcomer "
                                    f"before it took over ({TAKEOVER} in a row with none of the "
                                    "current one's) not used"))
        return epochs_used, reports, groups, problems + _doppler_problems(reports)
    if len(groups) > 1:
        others = ", ".join(f"{r.name} ({r.epochs} epochs)" for r in reports[1:])
        problems.append(Problem(-1, f"{len(groups)} observation sources of one receiver: "
                                    f"{used} used ({len(groups[used])} epochs, richest), "
                                    f"not used: {others}"))
    return groups[used], reports, groups, problems + _doppler_problems(reports)


def _station_chain(used: str, groups: dict[str, list[Epoch]]):
    """(epochs, StationFollower) when ``used``'s family has other RTCM stations and one takes
    over from another at some point (a stream that switched stations), else None: the
    family's epochs in time order, from the first station, as a live stream passes them."""
    fam = _family(used)
    keys = [k for k in groups if _family(k) == fam]
    if len(keys) < 2 or " station " not in used:
        return None
    seq = sorted(((e.time.seconds, k, e) for k in keys for e in groups[k]), key=lambda x: (x[0], x[1]))
    f = StationFollower(seq[0][1])
    out = []
    for t, k, e in seq:
        if f.feed(k, t):
            if f.changes and f.changes[-1][2] == t and f.key == k:
                _all_slipped(e)   # as a live stream marks a new source's first epoch
            out.append(e)
    return (out, f) if f.changes else None


def _all_slipped(epoch: Epoch) -> None:
    for so in epoch.sats.values():
        for sig in so.signals.values():
            sig.lli |= LLI_SLIP


def _doppler_problems(reports) -> list[Problem]:
    problems: list[Problem] = []
    for r in reports:
        if r.doppler.verdict in ("opposite sign", "inconsistent"):
            what = ("has the sign of the carrier-phase rate (expected the opposite)"
                    if r.doppler.verdict == "opposite sign" else
                    "does not follow the carrier-phase rate")
            problems.append(Problem(-1, f"{r.name}: Doppler {what} on "
                                        f"{r.doppler.checks - r.doppler.agree} of "
                                        f"{r.doppler.checks} checks: not used for slip "
                                        "detection"))
    return problems


class SourceSelector:
    """The live-stream counterpart of :func:`separate`: epochs in, only those of one source
    out. Epochs without carrier phases pass while no source is chosen; the first source with
    carrier phases is passed at once; a more lossless one (lower
    rank: RAWX before MSM before legacy) seen within ``settle_s`` of the first epoch takes
    over, once; after that the choice is final, and every epoch of another source is counted
    in ``dropped`` (source -> epochs). ``switched`` tells the caller the solver should
    treat its next epoch as a new stream (e.g. reset the filter)."""

    def __init__(self, settle_s: float = 10.0) -> None:
        self.settle_s = settle_s
        self.source: str | None = None
        self.dropped: dict[str, int] = {}
        self.switched = False
        self._t0: float | None = None
        self._final = False
        self._stations: StationFollower | None = None   # RTCM stations of the source's family

    def describe(self) -> str | None:
        """The source in use, with the RTCM stations it went through ("RTCM MSM station 17,
        then station 24 from 2018-07-15T00:05:02.000")."""
        f = self._stations
        if f is None or not f.changes:
            return self.source
        return ", then ".join([f.changes[0][0]] + [
            f"station {b.split(' station ')[1]} from {GPSTime.from_seconds(t).iso()}"
            for _, b, t in f.changes])

    def feed(self, epoch: Epoch) -> Epoch | None:
        key = source_key(epoch)
        self.switched = False
        if self.source is None:
            if not _phases([epoch]):
                return epoch  # nothing to choose by yet (single point positioning uses it)
            self.source, self._t0 = key, epoch.time.seconds
            self._stations = StationFollower(key)
            return epoch
        if " station " in key and _family(key) == _family(self.source):
            if self._stations.feed(key, epoch.time.seconds):
                if key != self.source:   # another station took over (:class:`StationFollower`)
                    self.source, self.switched = key, True
                return epoch
            self.dropped[key] = self.dropped.get(key, 0) + 1
            return None
        if key == self.source:
            return epoch
        rank = _RANK.get(key.split(" station ")[0], 9)
        cur = _RANK.get(self.source.split(" station ")[0], 9)
        if not self._final and rank < cur and _phases([epoch]) and \
                epoch.time.seconds - self._t0 <= self.settle_s:
            self.dropped[self.source] = self.dropped.get(self.source, 0)
            self.source, self._final, self.switched = key, True, True
            self._stations = StationFollower(key)
            return epoch
        self.dropped[key] = self.dropped.get(key, 0) + 1
        return None
