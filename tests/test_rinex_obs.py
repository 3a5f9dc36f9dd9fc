"""RINEX observation reader against the real files of ../shared/data (values read off the text)."""

import math
import re

import pytest

from gnss.io.rinex import is_rinex, iter_rinex_obs, read_rinex_obs, sniff, v2_to_v3
from gnss.time import GPSTime

OBS_FILES = ["rtklib/rinex/07590920.05o", "rtklib/rinex/30400920.05o",
             "cssrlib/SEPT078M1.21O", "cssrlib/3034078M1.21O"]


def _independent_epochs(path):
    """(epoch count, total satellites) from the epoch lines, counted with a plain regex."""
    text = path.read_text(encoding="latin-1").splitlines()
    body = text[next(i for i, ln in enumerate(text) if "END OF HEADER" in ln) + 1:]
    v3 = re.compile(r"^> \d{4} \d\d \d\d \d\d \d\d [ \d]\d\.\d{7}  [01]([ \d]{3})")
    v2 = re.compile(r"^ \d\d [ \d]\d [ \d]\d [ \d]\d [ \d]\d [ \d]\d\.\d{7}  [01]([ \d]{3})")
    n = sats = 0
    for ln in body:
        m = v3.match(ln) or v2.match(ln)
        if m:
            n += 1
            sats += int(m.group(1))
    return n, sats


@pytest.mark.parametrize("rel", OBS_FILES)
def test_epoch_and_satellite_counts(shared, rel):
    p = shared(rel)
    n, sats = _independent_epochs(p)
    f = read_rinex_obs(p)
    assert f.n_epochs == n
    assert sum(len(e.sats) for e in f.epochs) == sats
    assert f.rejects == []
    times = [e.time for e in f.epochs]
    assert times == sorted(times)


def test_rinex210_values_and_mapping(shared):
    f = read_rinex_obs(shared("rtklib/rinex/07590920.05o"))
    h = f.header
    assert h.version == 2.10 and h.marker_name == "0759"
    assert h.receiver_type == "TRIMBLE 5700" and h.antenna_type == "TRM29659.00"
    assert h.v2_obs_types == ["L1", "C1", "L2", "P2"]
    assert h.obs_types["G"] == ["L1C", "C1C", "L2W", "C2W"]
    assert h.interval == 30.0
    assert f.n_epochs == 120 and f.events == 3  # three "4  1" splice comments skipped
    # 2005-04-02 is a Saturday of GPS week 1316: tow = 6 * 86400.
    assert h.time_first == GPSTime(1316, 518400.0) == f.epochs[0].time
    ep = f.epochs[0]
    assert list(ep.sats) == ["G03", "G07", "G08", "G11", "G19", "G20", "G24", "G28"]
    g03 = ep.sats["G03"].signals
    # "  55923622.160    24767686.375    43647388.2424   24767684.8224": L1 C1 L2 P2
    assert g03["1C"].cp == 55923622.160 and g03["1C"].pr == 24767686.375
    assert g03["2W"].cp == 43647388.242 and g03["2W"].pr == 24767684.822
    assert g03["2W"].lli == 4 and g03["1C"].lli == 0  # RINEX 2 bit 2: anti-spoofing on
    assert set(g03) == {"1C", "2W"}
    # The spliced epoch " 05  4  2  0 48  0.0040000": receiver clock steering shows in seconds.
    e = next(e for e in f.epochs if abs(e.time.tow - (518400 + 48 * 60)) < 0.1)
    assert e.time.tow == pytest.approx(518400 + 48 * 60 + 0.004, abs=1e-6)
    assert e.sats["G01"].signals["1C"].cp == 1600872.379
    assert e.sats["G01"].signals["2W"].pr == 25881665.610


def test_rinex304_values(shared):
    f = read_rinex_obs(shared("cssrlib/SEPT078M1.21O"))
    h = f.header
    assert h.version == 3.04 and h.marker_name == "SEPT" and h.signal_strength_unit == "DBHZ"
    assert len(h.obs_types["G"]) == 14 and len(h.obs_types["E"]) == 12
    assert h.time_first == GPSTime.from_datetime(__import__("datetime").datetime(2021, 3, 19, 12))
    assert h.time_last - h.time_first == 59.0
    ep = f.epochs[0]
    assert len(ep.sats) == 23
    e01 = ep.sats["E01"].signals
    # "E01  27530612.397 5 144674360.16505        35.844    27530614.399 6 108036055.09606"
    assert (e01["1C"].pr, e01["1C"].cp, e01["1C"].cn0, e01["1C"].ssi) == \
        (27530612.397, 144674360.165, 35.844, 5)
    assert (e01["5Q"].pr, e01["5Q"].cp, e01["5Q"].ssi) == (27530614.399, 108036055.096, 6)
    g01 = ep.sats["G01"].signals
    # C1W/S1W without L1W: signal 1W has a code and C/N0 but no phase.
    assert g01["1W"].pr == 23733056.096 and g01["1W"].cn0 == 14.375 and math.isnan(g01["1W"].cp)
    assert g01["2W"].cp == 97183098.325
    ep30 = f.epochs[30]
    assert ep30.time - f.epochs[0].time == 30.0 and len(ep30.sats) == 23


def test_header_positions_against_truth(shared):
    """APPROX POSITION XYZ is a receiver estimate: metres from the surveyed truth of README."""
    truth = {"rtklib/rinex/30400920.05o": (-3978241.958, 3382840.234, 3649900.853),
             "cssrlib/SEPT078M1.21O": (-3962108.673, 3381309.574, 3668678.638),
             "cssrlib/3034078M1.21O": (-3959400.631, 3385704.533, 3667523.111)}
    for rel, t in truth.items():
        pos = read_rinex_obs(shared(rel)).header.approx_pos
        assert math.dist(pos, t) < 10.0, rel
    rover = read_rinex_obs(shared("rtklib/rinex/07590920.05o")).header.approx_pos
    base = read_rinex_obs(shared("rtklib/rinex/30400920.05o")).header.approx_pos
    assert math.dist(rover, base) == pytest.approx(3300, abs=100)  # README: 3.3 km baseline
    r = read_rinex_obs(shared("cssrlib/SEPT078M1.21O")).header.approx_pos
    b = read_rinex_obs(shared("cssrlib/3034078M1.21O")).header.approx_pos
    assert math.dist(r, b) == pytest.approx(5290, abs=20)  # README: 5.290 km


def test_incremental_reader_is_lazy(shared):
    p = shared("cssrlib/SEPT078M1.21O")
    consumed = 0

    def lines():
        nonlocal consumed
        with open(p, encoding="latin-1") as fh:
            for ln in fh:
                consumed += 1
                yield ln

    it = iter_rinex_obs(lines(), str(p))
    first = next(it)
    second = next(it)
    assert second.time - first.time == 1.0
    # header (31 lines) + two epochs of 1 + 23 lines + the look-ahead line, not the whole file
    assert consumed <= 31 + 2 * 24 + 1


def test_sniffing(shared, tmp_path):
    assert is_rinex(shared("cssrlib/SEPT078M.21P"))
    k = sniff(shared("rtklib/rinex/07590920.05o"))
    assert (k.version, k.file_type, k.system) == (2.10, "O", "G")
    assert not is_rinex(shared("pyubx2/pygpsdata-RXMRAWX.log"))
    assert not is_rinex(tmp_path)
    assert not is_rinex(tmp_path / "missing.obs")


def test_v2_mapping_table():
    assert v2_to_v3("G", "P1") == "C1W" and v2_to_v3("G", "C1") == "C1C"
    assert v2_to_v3("G", "L2") == "L2W" and v2_to_v3("G", "P2") == "C2W"
    assert v2_to_v3("G", "C2") == "C2X"
    assert v2_to_v3("R", "L2") == "L2P" and v2_to_v3("R", "C2") == "C2C"
    assert v2_to_v3("E", "L5") == "L5X" and v2_to_v3("E", "P1") is None
    assert v2_to_v3("G", "S1") == "S1C" and v2_to_v3("G", "D2") == "D2W"


def _v2_field(v, lli=" ", ssi=" "):
    return f"{v:14.3f}{lli}{ssi}" if v is not None else " " * 16


def _mixed_v211_text():
    """A RINEX 2.11 mixed file written by hand to the format: 14 satellites (continued satellite
    list), 8 observation types (2 lines per satellite), receiver clock offset, an event epoch."""
    hdr = [
        "     2.11           OBSERVATION DATA    M (MIXED)           RINEX VERSION / TYPE",
        "TEST                                                        MARKER NAME",
        "     8    C1    P1    L1    D1    S1    P2    L2    C2      # / TYPES OF OBSERV",
        "  2021     3    19    12     0    0.0000000     GPS         TIME OF FIRST OBS",
        "                                                            END OF HEADER",
    ]
    sats = [f"G{k:02d}" for k in range(1, 11)] + ["R01", "R02", "R24", "S20"]
    body = [" 21  3 19 12  0  0.0000000  0 14" + "".join(sats[:12]) + f"{0.000123456:12.9f}",
            " " * 32 + "".join(sats[12:])]
    for k, s in enumerate(sats):
        pr = 20000000.0 + 1000 * k
        vals = [pr + 0.1, pr + 0.2, 105000000.0 + k, -1234.5 + k, 45.0, pr + 3.3,
                81000000.0 + k, pr + 4.4]
        lli = ["1" if s == "G03" else " " for _ in vals]
        fl = [_v2_field(v, lli[j] if j in (2, 6) else " ", "7" if j == 2 else " ")
              for j, v in enumerate(vals)]
        body.append("".join(fl[:5]))
        body.append("".join(fl[5:]).rstrip())
    body += ["                            4  1",
             "A COMMENT INSIDE THE DATA                                   COMMENT",
             " 21  3 19 12  0 30.0000000  0  1G05",
             _v2_field(21000000.0) + " " * 32 + _v2_field(None),  # C1 and D1 only
             ""]
    return "\n".join(hdr + body) + "\n"


def test_rinex211_mixed_layout(tmp_path):
    p = tmp_path / "mixed.21o"
    p.write_text(_mixed_v211_text())
    f = read_rinex_obs(p)
    assert f.rejects == []
    assert f.n_epochs == 2 and f.events == 1
    e0 = f.epochs[0]
    assert len(e0.sats) == 14 and e0.clock_offset_s == 0.000123456
    g3 = e0.sats["G03"].signals
    pr = 20002000.0
    assert (g3["1C"].pr, g3["1C"].cp, g3["1C"].dop, g3["1C"].cn0) == (pr + 0.1, 105000002.0,
                                                                      -1232.5, 45.0)
    assert g3["1C"].lli == 1 and g3["1C"].ssi == 7 and g3["2W"].lli == 1
    assert g3["1W"].pr == pr + 0.2 and math.isnan(g3["1W"].cp)
    assert (g3["2W"].pr, g3["2W"].cp) == (pr + 3.3, 81000002.0) and g3["2X"].pr == pr + 4.4
    r24 = e0.sats["R24"].signals  # second satellite line, GLONASS mapping
    pr = 20000000.0 + 1000 * 12
    assert set(r24) == {"1C", "1P", "2P", "2C"}
    assert r24["1P"].pr == pr + 0.2 and r24["2P"].cp == 81000012.0 and r24["2C"].pr == pr + 4.4
    s20 = e0.sats["S20"].signals
    assert set(s20) == {"1C"} and s20["1C"].pr == 20013000.1
    e1 = f.epochs[1]
    assert e1.time - e0.time == 30.0 and list(e1.sats) == ["G05"]
    g5 = e1.sats["G05"].signals["1C"]
    assert g5.pr == 21000000.0 and math.isnan(g5.dop)


def test_rinex302_beidou_b1_is_band_2(tmp_path):
    text = "\n".join([
        "     3.02           OBSERVATION DATA    C                   RINEX VERSION / TYPE",
        "C    3 C1I L1I S1I                                          SYS / # / OBS TYPES",
        "  2021     3    19    12     0    0.0000000     GPS         TIME OF FIRST OBS",
        "                                                            END OF HEADER",
        "> 2021 03 19 12 00  0.0000000  0  1",
        "C06  37000000.125 7 192600000.500 7        35.000",
        ""])
    p = tmp_path / "bds.rnx"
    p.write_text(text)
    f = read_rinex_obs(p)
    assert f.rejects == []
    sig = f.epochs[0].sats["C06"].signals["2I"]
    assert (sig.pr, sig.cp, sig.cn0, sig.ssi) == (37000000.125, 192600000.5, 35.0, 7)
