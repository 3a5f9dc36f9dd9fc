"""RINEX 4 navigation and observation files (IGS broadcast files have been RINEX 4 since 2023).

No RINEX 4 file is in ../shared/data, so the tests write one from a real RINEX 3.04 file by the
RINEX 4.00 layout: a ``> EPH SV MESSAGE`` line before each record (its body unchanged, 'e'
exponents), a fourth GLONASS FDMA orbit line, the header's GPS Klobuchar line moved into a
``> ION G01 LNAV`` record, and records the models do not use (a GPS CNAV ephemeris, STO, EOP,
Galileo NeQuick ION) that must be counted, not read as ephemerides."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from gnss.io.rinex import read_rinex_nav, read_rinex_obs
from gnss.io.rinex.common import label
from tests.test_rinex_roundtrip import _assert_stores_equal, assert_epochs_equal

ROOT = Path(__file__).resolve().parent.parent
CS = "cssrlib/"
NAVS = [CS + "SEPT078M.21P", "geofis-ppk/base_2022-02-25_00-00-00_GNSS-1.nav"]


def _message(sat: str) -> str:
    prn = int(sat[1:])
    return {"G": "LNAV", "J": "LNAV", "E": "INAV", "R": "FDMA", "S": "SBAS", "I": "LNAV",
            "C": "D2" if prn <= 5 or prn >= 59 else "D1"}[sat[0]]


def _v4_header(head: list[str]) -> list[str]:
    out = ["     4.00" + head[0][9:]]
    for ln in head[1:]:
        if label(ln) in ("IONOSPHERIC CORR", "TIME SYSTEM CORR"):
            continue   # records in RINEX 4
        if label(ln) == "END OF HEADER":
            out.append(f"{'10.1234/not-a-real-doi':60s}DOI")
        out.append(ln)
    return out


def _klobuchar_record(head: list[str]) -> list[str]:
    """The header's GPSA/GPSB as a RINEX 4 ION LNAV record (4X,I4,5(1X,I2.2),3D19.12 ...)."""
    ion = {ln[:4].strip(): [float(ln[5 + 12 * i:17 + 12 * i].replace("D", "E")) for i in range(4)]
           for ln in head if label(ln) == "IONOSPHERIC CORR" and ln[:4] in ("GPSA", "GPSB")}
    a, b = ion["GPSA"], ion["GPSB"]
    e = lambda v: f"{v:19.12e}"  # noqa: E731
    return ["> ION G01 LNAV", "    2021 03 19 00 00 00" + "".join(map(e, a[:3])),
            "    " + "".join(map(e, [a[3]] + b[:3])), "    " + e(b[3]) + e(1.0)]


def to_rinex4(src: Path, dst: Path) -> dict:
    """Write ``src`` (RINEX 3.04 navigation) as RINEX 4.00 navigation; what was added."""
    lines = src.read_text().splitlines()
    end = next(i for i, ln in enumerate(lines) if label(ln) == "END OF HEADER")
    head, body = lines[:end + 1], lines[end + 1:]
    out = _v4_header(head)
    has_ion = any(ln[:4] == "GPSA" and label(ln) == "IONOSPHERIC CORR" for ln in head)
    if has_ion:
        out += _klobuchar_record(head)
    recs: list[list[str]] = []
    for ln in body:
        if not ln.strip():
            continue
        if ln[:1] != " ":
            recs.append([ln])
        else:
            recs[-1].append(ln)
    out += ["> STO G01 LNAV", "    2021 03 19 00 00 00 GPUT     UTC(USNO)",
            "     4.706400000000e+05 0.000000000000e+00 0.000000000000e+00 0.000000000000e+00",
            "> EOP G01 CNVX", "    2021 03 19 00 00 00" + f"{0.0:19.12e}" * 3,
            "    " + f"{0.0:19.12e}" * 3, "    " + f"{0.0:19.12e}" * 3,
            "> ION E08 IFNV", "    2021 03 19 00 00 00" + f"{45.5:19.12e}" + f"{0.0:19.12e}" * 2,
            "    " + f"{0.0:19.12e}"]
    gps = next((r for r in recs if r[0][0] == "G"), None)
    if gps is not None:   # a CNAV record has 9 lines: not an ephemeris the models read
        out += [f"> EPH {gps[0][:3]} CNAV"] + [ln.replace("D", "e") for ln in gps + gps[-1:]]
    for rec in recs:
        sat = rec[0][:3]
        out.append(f"> EPH {sat} {_message(sat)}")
        out += [ln.replace("D", "e") for ln in rec]
        if sat[0] == "R":
            out.append("    " + f"{0.0:19.12e}" * 4)   # status flags, delay L1/L2, URAI, health
    dst.write_text("\n".join(out) + "\n")
    return {"records": len(recs), "cnav": gps is not None, "ion": has_ion}


@pytest.mark.parametrize("rel", NAVS)
def test_rinex4_nav_reads_as_its_rinex3_original(shared, tmp_path, rel):
    src = Path(shared(rel))
    v4 = tmp_path / (src.stem + "_v4.rnx")
    made = to_rinex4(src, v4)
    a, b = read_rinex_nav(src), read_rinex_nav(v4)
    assert b.header.version == 4.0 and not b.rejects
    assert b.records == a.records and b.duplicates == a.duplicates and sum(a.records.values()) > 100
    assert len(list(b.store.all())) == len(list(a.store.all()))
    _assert_stores_equal(a.store, b.store)   # every field of every ephemeris, and the Klobuchar
    assert (b.store.iono is not None) == made["ion"]
    if made["ion"]:   # full D19.12 here against D12.4 in the 3.04 header
        assert b.store.iono.alpha == pytest.approx(a.store.iono.alpha, rel=1e-4)
    skipped = dict(b.skipped)
    for k, v in a.skipped.items():
        assert skipped.pop(k) == v
    want = {"STO LNAV records (not used)": 1, "EOP CNVX records (not used)": 1,
            "ION IFNV records (not used)": 1}
    if made["cnav"]:
        want["G CNAV ephemerides (message type not used)"] = 1
    assert skipped == want


def test_rinex4_bad_record_lines_are_named(shared, tmp_path):
    v4 = tmp_path / "v4.rnx"
    to_rinex4(Path(shared(NAVS[0])), v4)
    lines = v4.read_text().splitlines()
    end = next(i for i, ln in enumerate(lines) if label(ln) == "END OF HEADER")
    lines.insert(end + 1, "    stray line")
    ion = lines.index("> ION G01 LNAV")
    del lines[ion + 2:ion + 4]          # truncated ION record
    lines.insert(ion + 2, "> EPH")      # a record line without SV and message
    v4.write_text("\n".join(lines) + "\n")
    f = read_rinex_nav(v4)
    why = {r.line: r.reason for r in f.rejects}
    assert why[end + 2] == "line before the first '>' record line: skipped"
    assert "ION G01 LNAV: 1 of 3 data lines" in why[ion + 1]
    assert "is not '> TYPE SV MESSAGE'" in why[ion + 3]
    assert f.store.iono is None   # the broken ION record was the only Klobuchar
    assert sum(f.records.values()) == sum(read_rinex_nav(Path(shared(NAVS[0]))).records.values())


def _obs_to_v4(src: Path, dst: Path) -> None:
    lines = src.read_text().splitlines()
    lines[0] = "     4.00" + lines[0][9:]
    end = next(i for i, ln in enumerate(lines) if label(ln) == "END OF HEADER")
    lines[end:end] = [f"{'CC BY 4.0':60s}LICENSE OF USE",
                      f"{'https://example.org/station':60s}STATION INFORMATION"]
    dst.write_text("\n".join(lines) + "\n")


def test_rinex4_obs_reads_as_rinex3(shared, tmp_path):
    src = Path(shared(CS + "SEPT078M1.21O"))
    v4 = tmp_path / "SEPT_v4.rnx"
    _obs_to_v4(src, v4)
    a, b = read_rinex_obs(src), read_rinex_obs(v4)
    assert b.header.version == 4.0 and not b.rejects
    assert assert_epochs_equal(a.epochs, b.epochs) > 1000


def test_post_on_rinex4_files_gives_the_rinex3_solutions(shared, tmp_path):
    """The cssrlib pair with RINEX 4 rover, base and navigation: the same .pos as from 3.04."""
    rover, base, nav = (Path(shared(CS + n)) for n in ("SEPT078M1.21O", "3034078M1.21O",
                                                       "SEPT078M.21P"))
    r4, b4, n4 = tmp_path / "r4.rnx", tmp_path / "b4.rnx", tmp_path / "n4.rnx"
    _obs_to_v4(rover, r4)
    _obs_to_v4(base, b4)
    to_rinex4(nav, n4)
    out = {}
    for tag, files in (("v3", (rover, base, nav)), ("v4", (r4, b4, n4))):
        pos = tmp_path / f"{tag}.pos"
        p = subprocess.run([sys.executable, "-m", "tools.cli", "post", str(files[0]), str(files[1]),
                            "--nav", str(files[2]), "--no-progress", "-o", str(pos)],
                           cwd=ROOT, capture_output=True, text=True, timeout=300)
        assert p.returncode == 0, p.stderr
        out[tag] = [ln for ln in pos.read_text().splitlines() if not ln.startswith("%")]
    assert len(out["v3"]) == 60 and out["v4"] == out["v3"]
