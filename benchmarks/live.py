"""Benchmark of ``coopland live`` against RTKLIB's rtkrcv on the same real-time replay.

Set-up (all on loopback, every process stopped by its PID): the STR24 (rover) and STR17
(base) logs are replayed at SPEED x real time (default 10: 10 rover epochs per second) by
two epoch-paced feeders sharing one clock (:mod:`tools.live.pacing`) into two RTKLIB
``str2str`` casters. Each caster serves its stream as an NTRIP mount (``ntripc://``, read by
``coopland live``) and as a TCP server (read by ``rtkrcv`` and by a probe): str2str writes
every chunk to all its outputs in one cycle, so all three readers get the same bytes at the
same moment. (rtkrcv reads TCP because Debian's rtkrcv 2.4.3 b34 maps its option
``inpstr-type=ntripcli`` to an FTP stream.)

Peers, in the same run: ``coopland live --mode kinematic`` (subprocess, as a user runs it)
and ``rtkrcv`` (under faketime at the data's date, since RTKLIB dates MSM from the PC clock;
the monotonic clock stays real). Both: kinematic, L1+L2, GPS+GLONASS+Galileo+QZSS+BeiDou,
15 deg mask, fix-and-hold, ratio 3, max age 30 s, broadcast iono/Saastamoinen, the base
position from the base stream's 1006, solutions to a TCP server read by this script.
rtkrcv runs GLONASS AR off (its 2.4.3 has no calibration; ours calibrates and fixes
GLONASS from epoch 25, more work for us) at its default 10 ms server cycle.

Latency, defined the same way for both: from the moment the rover epoch's last byte reached
the probe's socket (a plain TCP client of the rover caster that keeps every chunk with its
kernel receive stamp and decodes them with the project's StreamDecoder after the run, so that
its decoding does not take a core while the peers work), to the moment that epoch's solution line reached this script's socket from the
peer's output - both the kernel's receive timestamps (``recv_stamped``), so that the moments
this script's own threads get the interpreter do not enter either peer's figure. It covers the
peer's read, decode, base matching (ours waits for the base epoch of the same time; rtkrcv
takes the base data it has), solve and output write, plus the loopback hops.
``latency_ms_p50/p99`` ours, ``rtkrcv_latency_ms_p50/p99`` rtkrcv's, over the epochs both
output; ``latency_ratio_vs_rtkrcv`` = ours p99 / rtkrcv p99.

``epochs``: rover epochs the probe saw; ``epochs_out``: of them, those our live solution
stream reported (a .pos line or a "% no solution" line); ``same_as_post``: ``coopland post``
on the same files (base position from the log, as post reads it) gives the same status and
position (1e-6 m, from the full-precision JSON output) on every epoch not flagged
``base_late`` (``base_late_epochs`` counts those; ``coopland live`` gets ``--nav`` with the
two logs and ``--base-pos`` with the 1006 position, the a-priori information post has from
the whole files; without them the first epochs differ until the ephemerides and 1006
arrive). ``cpu_s_per_epoch``: CPU time (user+system) of the coopland live process per
epoch (``rtkrcv_cpu_s_per_epoch`` likewise, per epoch it output); ``cpu_ratio_vs_rtkrcv``:
ours / rtkrcv's CPU time over the whole replay (both read every rover epoch).
``parts_ms_p50`` / ``parts_ms_p99`` / ``parts_ms_slowest_5pct_mean``: our latency split into
transport, decode, wait (for the base epoch) and solve (:func:`latency_parts`); with
``--probe-base`` also ``base_lag_ms_*`` (how much later than the rover epoch its base epoch
reached a probe of the base caster: the casters' own timing, not ours) and ``after_base_ms_*``
(our latency minus that lag) (:func:`base_lag_parts`). Absolute times move with the machine's load
(printed as ``load_avg_1min``); the ratio is measured in one run.
Last stdout line: one JSON object.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import socket
import struct
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

from gnss.io.reader import StreamDecoder, read_log  # noqa: E402
from gnss.obs import Epoch  # noqa: E402
from gnss.rtk import RtkOptions, post_process  # noqa: E402
from live_helpers import Feeder, Proc, free_port, listening, wait_port  # noqa: E402
from tools.live.pacing import ReplayClock  # noqa: E402

DATA = (ROOT / ".." / "shared" / "data" / "swift-gnss-converters").resolve()
ROVER = DATA / "week-rollover-STR24.rtcm3"
BASE = DATA / "week-rollover-STR17.rtcm3"
LOOP = "127.0.0.1"
FAKETIME_LIB = "/usr/lib/x86_64-linux-gnu/faketime/libfaketime.so.1"

RTKRCV_CONF = """pos1-posmode=kinematic
pos1-frequency=l1+2
pos1-soltype=forward
pos1-elmask=15
pos1-dynamics=on
pos1-ionoopt=brdc
pos1-tropopt=saas
pos1-sateph=brdc
pos1-navsys=61
pos2-armode=fix-and-hold
pos2-gloarmode=off
pos2-arthres=3
pos2-arlockcnt=0
pos2-arelmask=15
pos2-maxage=30
out-solformat=xyz
out-timeform=tow
out-outhead=off
ant2-postype=rtcm
misc-timeinterp=off
misc-svrcycle=10
misc-navmsgsel=all
inpstr1-type=tcpcli
inpstr1-path={rover}
inpstr1-format=rtcm3
inpstr2-type=tcpcli
inpstr2-path={base}
inpstr2-format=rtcm3
outstr1-type=tcpsvr
outstr1-path=:{out}
outstr1-format=xyz
"""


SO_TIMESTAMPNS = getattr(socket, "SO_TIMESTAMPNS", 35)   # Linux: kernel receive time of the data


def stamp_arrivals(sock: socket.socket) -> None:
    """Ask the kernel to stamp the data this socket receives (see :func:`recv_stamped`)."""
    try:
        sock.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMPNS, 1)
    except OSError:
        pass


def recv_stamped(sock: socket.socket) -> tuple[bytes, float]:
    """(data, when it arrived [s, time.time() clock]). The kernel's receive timestamp where it
    gives one (Linux TCP: of the newest segment read), else the time recv returned. Why the
    kernel's: this script's threads (the probe decoding, the feeders, the readers) share one
    interpreter, and a reader waiting for it stamped a line milliseconds after the line was in
    its socket - noise on both peers' latency that is the benchmark's, not theirs."""
    data, anc, _, _ = sock.recvmsg(65536, socket.CMSG_SPACE(16))
    for level, kind, raw in anc:
        if level == socket.SOL_SOCKET and kind == SO_TIMESTAMPNS and len(raw) >= 16:
            sec, nsec = struct.unpack("qq", raw[:16])
            return data, sec + nsec * 1e-9
    return data, time.time()


class LineReader(threading.Thread):
    """Reads a peer's solution socket; every line with its arrival (:func:`recv_stamped`)."""

    def __init__(self, port: int, timeout: float = 10.0) -> None:
        super().__init__(daemon=True)
        wait_port(port, timeout)
        self.sock = socket.create_connection((LOOP, port))
        self.sock.settimeout(0.2)
        self.lines: list[tuple[float, str]] = []
        self.stop = threading.Event()

    def run(self) -> None:
        buf = b""
        stamp_arrivals(self.sock)
        while not self.stop.is_set():
            try:
                data, t = recv_stamped(self.sock)
            except socket.timeout:
                continue
            except OSError:
                break
            if not data:
                break
            buf += data
            *lines, buf = buf.split(b"\n")
            self.lines += [(t, ln.decode("ascii", "replace").strip()) for ln in lines]
        self.sock.close()


class Probe(threading.Thread):
    """A TCP client of a caster (the rover's; with ``--probe-base`` the base's too): when each
    epoch's last byte arrived (:func:`recv_stamped`). The chunks are kept with their kernel
    stamps and decoded after the run (:meth:`arrivals`): decoding them as they come put this
    script's interpreter on a core at the very moment both peers work on the epoch (about
    1 ms of CPU per epoch and probe on the 2-core machine), and the stamps do not depend on
    when the chunk is decoded."""

    def __init__(self, port: int, time_hint) -> None:
        super().__init__(daemon=True)
        wait_port(port)
        self.sock = socket.create_connection((LOOP, port))
        self.sock.settimeout(0.2)
        self.time_hint = time_hint
        self.chunks: list[tuple[bytes, float]] = []
        self.stop = threading.Event()
        self._arrival: dict[float, float] | None = None

    def run(self) -> None:
        stamp_arrivals(self.sock)
        while not self.stop.is_set():
            try:
                data, t = recv_stamped(self.sock)
            except socket.timeout:
                continue
            if not data:
                break
            self.chunks.append((data, t))
        self.sock.close()

    @property
    def arrival(self) -> dict[float, float]:
        """Epoch time of week [s, 0.1 s keys] -> when its last byte arrived [s]; decoded
        once, after the run."""
        if self._arrival is None:
            dec, out = StreamDecoder(self.time_hint), {}
            for data, t in list(self.chunks):
                for o in dec.feed(data):
                    if isinstance(o, Epoch):
                        out.setdefault(round(o.time.tow, 1) % 604800.0, t)
            self._arrival = out
        return self._arrival


def caster(feed_port: int, mount: str, tries: int = 3) -> tuple[Proc, int, int]:
    # -s 0: no inactivity timeout (str2str drops an input silent for 10 s and the first
    # burst after its reconnection is lost). A port free_port() found free can be taken
    # before str2str binds it (str2str then exits: "stream server start error"; seen once
    # in some fifty runs): new ports, up to ``tries`` times.
    why = ""
    for _ in range(tries):
        ntrip, tcp = free_port(), free_port()
        if ntrip == tcp:
            continue
        try:
            return listening([shutil.which("str2str"), "-in", f"tcpcli://{LOOP}:{feed_port}",
                              "-out", f"ntripc://:{ntrip}/{mount}:benchmark", "-out",
                              f"tcpsvr://:{tcp}", "-r", "200", "-s", "0"], ntrip, tcp,
                             tries=1), ntrip, tcp
        except RuntimeError as e:
            why = str(e)
    raise RuntimeError(f"caster {mount}: {why or 'no two free ports'} ({tries} tries)")


def cpu_s(pid: int) -> float:
    with open(f"/proc/{pid}/stat") as f:
        parts = f.read().rsplit(")", 1)[1].split()
    return (int(parts[11]) + int(parts[12])) / os.sysconf("SC_CLK_TCK")


def tow_of(line: str) -> float | None:
    """TOW of a .pos line ('WEEK TOW ...' or '% WEEK TOW no solution: ...')."""
    p = line.lstrip("% ").split()
    if len(p) >= 2:
        try:
            int(p[0])
            return round(float(p[1]), 1) % 604800.0  # "2009 604800.000" is tow 0 of 2010
        except ValueError:
            return None
    return None


def pct(v, q):
    return round(float(np.percentile(v, q)), 2) if len(v) else None


def latency_parts(recs: list[dict], total_s: dict[float, float]) -> dict:
    """Where our latency goes, from the JSON output's per-epoch times: ``transport`` (the
    probe's arrival -> our reader's, plus solved -> the line at this script's socket),
    ``decode`` (our reader -> the rover epoch decoded, including the time the engine was
    busy with something else), ``wait`` (decoded -> solve start: the base epoch of the same
    time arriving and being decoded), ``solve`` (the RTK update). p50 and p99 of each over
    ``total_s``'s epochs, and their means over the slowest 5 % (what makes the p99)."""
    rows = []
    for r in recs:
        k = round(r["tow"], 1) % 604800.0
        if k in total_s and r["latency_ms"] is not None:
            tot = total_s[k] * 1e3
            lat, w, sv = r["latency_ms"], r["wait_ms"], r["solve_ms"]
            rows.append((tot, tot - lat, lat - w - sv, w, sv))
    if not rows:
        return {}
    a = np.array(rows)
    slow = a[a[:, 0] >= np.percentile(a[:, 0], 95)]
    names = ("transport", "decode", "wait", "solve")
    return {"parts_ms_p50": {n: pct(a[:, i + 1], 50) for i, n in enumerate(names)},
            "parts_ms_p99": {n: pct(a[:, i + 1], 99) for i, n in enumerate(names)},
            "parts_ms_slowest_5pct_mean": {n: round(float(slow[:, i + 1].mean()), 2)
                                           for i, n in enumerate(names)}}


def base_lag_parts(rover_at: dict, base_at: dict, total_s: dict[float, float]) -> dict:
    """``--probe-base``: how much later than the rover's epoch the base epoch of the same time
    reached the probes (``base_lag_ms``: 0 when it came first), and our latency after it
    (``after_base_ms`` = latency - lag: base decoding, satellite states, solve, output), p50
    and p99 over ``total_s``'s epochs and their means over the slowest 5 % of our latency."""
    rows = [(tot * 1e3, max(0.0, base_at[k] - rover_at[k]) * 1e3)
            for k, tot in total_s.items() if k in base_at]
    if not rows:
        return {}
    a = np.array(rows)
    after = a[:, 0] - a[:, 1]
    slow = a[:, 0] >= np.percentile(a[:, 0], 95)
    return {"base_lag_ms_p50": pct(a[:, 1], 50), "base_lag_ms_p99": pct(a[:, 1], 99),
            "base_lag_ms_slowest_5pct_mean": round(float(a[slow, 1].mean()), 2),
            "after_base_ms_p50": pct(after, 50), "after_base_ms_p99": pct(after, 99),
            "after_base_ms_slowest_5pct_mean": round(float(after[slow].mean()), 2),
            "epochs_with_base_probe": len(rows)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--speed", type=float, default=10.0)
    ap.add_argument("--epochs", type=int, default=0,
                    help="stop after about N rover epochs (N / speed s of the 1 Hz replay; 0: all)")
    ap.add_argument("--probe-base", action="store_true",
                    help="also stamp the base epochs' arrival (a second decoding probe in this "
                         "script: more load on the machine) and split our latency into the "
                         "base's lag behind the rover and what follows it (base_lag_*)")
    args = ap.parse_args()
    for tool in ("str2str", "rtkrcv", "faketime"):
        if shutil.which(tool) is None:
            print(json.dumps({"error": f"{tool} not installed (apt-get install -y rtklib "
                              "faketime)"}))
            return 1
    if not ROVER.exists():
        print(json.dumps({"error": f"shared data not present: {ROVER}"}))
        return 1
    from gnss.time import parse_time_hint

    hint_text = "2018-07-14"
    hint = parse_time_hint(hint_text)
    base_log = read_log(BASE, time_hint=hint)
    base_pos = base_log.station_ecef
    work = Path(tempfile.mkdtemp(prefix="live-bench-"))
    procs: list[Proc] = []
    threads = []
    probe_b = None
    clock = ReplayClock(args.speed, 2)
    fr = Feeder(ROVER, args.speed, clock, port=free_port())
    fb = Feeder(BASE, args.speed, clock, port=free_port())
    try:
        cr, r_ntrip, r_tcp = caster(fr.port, "ROVER")
        cb, b_ntrip, b_tcp = caster(fb.port, "BASE")
        procs += [cr, cb]
        fr.wait_clients(1)
        fb.wait_clients(1)
        ours_port, rk_port = free_port(), free_port()
        live = Proc([sys.executable, "-m", "tools.cli", "live",
                     "--rover", f"ntrip://{LOOP}:{r_ntrip}/ROVER",
                     "--base", f"ntrip://{LOOP}:{b_ntrip}/BASE", "--time-hint", hint_text,
                     "--nav", ROVER, "--nav", BASE, "--base-pos", *map(repr, base_pos),
                     "--out", f"pos+tcpsrv://{LOOP}:{ours_port}",
                     "--out", f"json+file:{work / 'live.json'}", "--quiet",
                     "--log-raw", work / "raw"],
                    cwd=ROOT, env=dict(os.environ, PYTHONPATH=str(ROOT)),
                    stderr=open(work / "live.err", "w"))
        procs.append(live)
        (work / "rtk.conf").write_text(RTKRCV_CONF.format(rover=f"{LOOP}:{r_tcp}",
                                                          base=f"{LOOP}:{b_tcp}", out=rk_port))
        env = dict(os.environ, FAKETIME="@2018-07-14 23:49:55", LD_PRELOAD=FAKETIME_LIB,
                   FAKETIME_DONT_FAKE_MONOTONIC="1")
        rk = Proc([shutil.which("rtkrcv"), "-s", "-p", free_port(), "-o", work / "rtk.conf"],
                  cwd=work, env=env)
        procs.append(rk)
        ours, theirs = LineReader(ours_port, 120.0), LineReader(rk_port)
        probe = Probe(r_tcp, hint)
        threads = [ours, theirs, probe]
        probe_b = Probe(b_tcp, hint) if args.probe_base else None
        if probe_b is not None:
            threads.append(probe_b)
        for t in threads:
            t.start()
        # both peers connected to both casters before the first byte
        end = time.monotonic() + 120
        while time.monotonic() < end and live.p.poll() is None and \
                (work / "live.err").read_text().count(": connected") < 2:
            time.sleep(0.1)
        time.sleep(2.0)  # rtkrcv too
        cpu0 = {p.pid: cpu_s(p.pid) for p in (live, rk)}
        fr.start()
        fb.start()
        # --epochs N: N / speed seconds of the 1 Hz replay (the probe decodes after the run)
        t_stop = time.monotonic() + (args.epochs / args.speed if args.epochs else 1e9)
        while not (fr.done.is_set() and fb.done.is_set()) and time.monotonic() < t_stop:
            time.sleep(0.2)
        time.sleep(3.0)  # the last solutions
        cpu1 = {p.pid: cpu_s(p.pid) for p in (live, rk)}
        live.stop()
        rk.stop()
    finally:
        for t in threads:
            t.stop.set()
            if t.ident is not None:
                t.join(2)
        fr.close()
        fb.close()
        for p in procs:
            p.stop()
    arrival = probe.arrival
    if args.epochs:   # the first N epochs: those the probe saw after the stop are not counted
        arrival = dict(sorted(arrival.items(), key=lambda kv: kv[1])[:args.epochs])
    ours_t = {}
    for t, ln in ours.lines:
        tow = tow_of(ln) if ln[:1].isdigit() or "no solution" in ln else None
        if tow is not None and tow in arrival:
            ours_t.setdefault(tow, t)
    rk_t = {}
    for t, ln in theirs.lines:
        tow = tow_of(ln)
        if tow is not None and tow in arrival:
            rk_t.setdefault(tow, t)
    both = sorted(set(ours_t) & set(rk_t))
    lat_o = np.array([ours_t[k] - arrival[k] for k in both]) * 1e3
    lat_r = np.array([rk_t[k] - arrival[k] for k in both]) * 1e3
    lat_all = np.array([ours_t[k] - arrival[k] for k in ours_t]) * 1e3
    # same as post: JSON (full precision ECEF) against post_process on the same files
    recs = [json.loads(x) for x in (work / "live.json").read_text().splitlines() if x]
    rover_log = read_log(ROVER, time_hint=hint)
    post = {round(s.time.tow, 1) % 604800.0: s
            for s in post_process(rover_log, base_log, RtkOptions())}
    late, compared, mismatch = 0, 0, []
    for r in recs:
        if r["base_late"]:
            late += 1
            continue
        p = post.get(round(r["tow"], 1) % 604800.0)
        if p is None:
            continue
        compared += 1
        d = (float(np.max(np.abs(np.array(r["ecef"]) - p.pos)))
             if p.ok and r["ecef"] is not None else 0.0)
        if p.status != r["q"] or d > 1e-6 or p.ok != (r["ecef"] is not None):
            mismatch.append(f"tow {r['tow']}: live {r['status']} post {p.status} d {d:.2g} m")
    same = not mismatch
    parts = latency_parts(recs, {k: ours_t[k] - arrival[k] for k in both})
    if probe_b is not None:
        parts.update(base_lag_parts(arrival, probe_b.arrival,
                                    {k: ours_t[k] - arrival[k] for k in both}))
    n_ep = len(arrival)
    out = {
        "speed": args.speed,
        "epochs": n_ep,
        "epochs_out": len(ours_t),
        "epochs_missing": sorted(set(arrival) - set(ours_t))[:5],
        "same_as_post": bool(same and compared > 0),
        "compared_with_post": compared,
        "post_mismatches": len(mismatch),
        "first_mismatch": mismatch[0] if mismatch else "",
        "base_late_epochs": late,
        "latency_ms_p50": pct(lat_o, 50),
        "latency_ms_p99": pct(lat_o, 99),
        "latency_ms_max": round(float(lat_o.max()), 2) if len(lat_o) else None,
        "latency_ms_p99_all_epochs": pct(lat_all, 99),
        "cpu_s_per_epoch": round((cpu1[live.pid] - cpu0[live.pid]) / max(1, len(ours_t)), 5),
        "rtkrcv_epochs_out": len(rk_t),
        "rtkrcv_latency_ms_p50": pct(lat_r, 50),
        "rtkrcv_latency_ms_p99": pct(lat_r, 99),
        "rtkrcv_cpu_s_per_epoch": round((cpu1[rk.pid] - cpu0[rk.pid]) / max(1, len(rk_t)), 5),
        # both processes read all n_ep rover epochs (rtkrcv outputs only some): CPU per epoch in
        "cpu_ratio_vs_rtkrcv": round((cpu1[live.pid] - cpu0[live.pid]) /
                                     max(1e-9, cpu1[rk.pid] - cpu0[rk.pid]), 3),
        "latency_ratio_vs_rtkrcv": (round(float(np.percentile(lat_o, 99) /
                                                np.percentile(lat_r, 99)), 3)
                                    if len(lat_o) and len(lat_r) else None),
        "epochs_compared_with_rtkrcv": len(both),
        **parts,
        "load_avg_1min": round(os.getloadavg()[0], 2),
    }
    if not os.environ.get("LIVE_BENCH_KEEP"):
        shutil.rmtree(work, ignore_errors=True)
    else:
        out["work_dir"] = str(work)
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
