"""Bad RINEX input: clear errors naming the file, rejects with line numbers, no tracebacks."""

import math
from pathlib import Path
import random

import pytest

from gnss.io.rinex import read_rinex_nav, read_rinex_obs

OBS2 = "rtklib/rinex/07590920.05o"
OBS3 = "cssrlib/SEPT078M1.21O"
NAV2 = "rtklib/rinex/07590920.05n"
NAV3 = "cssrlib/SEPT078M.21P"


def _lines(p):
    return p.read_text(encoding="latin-1").splitlines(keepends=True)


def _end_of_header(lines):
    return next(i for i, ln in enumerate(lines) if "END OF HEADER" in ln)


@pytest.mark.parametrize("reader", [read_rinex_obs, read_rinex_nav])
def test_empty_garbage_directory_missing(tmp_path, reader):
    empty = tmp_path / "empty.rnx"
    empty.write_bytes(b"")
    with pytest.raises(ValueError, match="empty.rnx.*empty file"):
        reader(empty)
    junk = tmp_path / "junk.bin"
    junk.write_bytes(bytes(random.Random(1).randrange(256) for _ in range(5000)))
    with pytest.raises(ValueError, match="junk.bin.*not a RINEX file"):
        reader(junk)
    with pytest.raises(OSError, match="is a directory"):
        reader(tmp_path)
    with pytest.raises(OSError, match="nope.rnx"):
        reader(tmp_path / "nope.rnx")


def test_wrong_kind_and_unended_header(shared, tmp_path):
    with pytest.raises(ValueError, match="SEPT078M.21P.*not an observation file"):
        read_rinex_obs(shared(NAV3))
    with pytest.raises(ValueError, match="SEPT078M1.21O.*not a navigation file"):
        read_rinex_nav(shared(OBS3))
    head = _lines(shared(OBS3))[:10]
    p = tmp_path / "cut_header.21o"
    p.write_text("".join(head))
    with pytest.raises(ValueError, match="cut_header.21o.*no END OF HEADER"):
        read_rinex_obs(p)


@pytest.mark.parametrize("rel", [OBS3, OBS2])
def test_truncated_observation_file(shared, tmp_path, rel):
    lines = _lines(shared(rel))
    full = read_rinex_obs(shared(rel))
    # Cut in the middle of the 11th epoch (after its epoch line and 3 satellites).
    h = _end_of_header(lines) + 1
    starts = [i for i in range(h, len(lines)) if lines[i].startswith((">", " 05  4"))]
    cut = starts[10] + 4  # one line per satellite in both files (RINEX 2: 4 types, 5 a line)
    p = tmp_path / "trunc.rnx"
    p.write_text("".join(lines[:cut]))
    f = read_rinex_obs(p)
    assert f.n_epochs == 11
    assert len(f.epochs[10].sats) == 3
    assert [e.time for e in f.epochs[:10]] == [e.time for e in full.epochs[:10]]
    (rej,) = f.rejects
    assert rej.file == str(p) and rej.line == starts[10] + 1 and "truncated epoch" in rej.reason


def test_garbage_lines_and_bad_numbers_are_counted(shared, tmp_path):
    lines = _lines(shared(OBS3))
    h = _end_of_header(lines) + 1
    starts = [i for i in range(h, len(lines)) if lines[i].startswith(">")]
    bad = list(lines)
    # A corrupted number in epoch 6's first satellite, garbage between epochs 20 and 21 and a
    # broken epoch line (epoch 40, whose satellites are then skipped as lines outside an epoch).
    i6 = starts[5] + 1
    bad[i6] = bad[i6][:5] + "12x45678.397" + bad[i6][17:]
    bad[starts[39]] = "> 2021 03 1? 12 00 39.0000000  0 23\n"
    bad.insert(starts[20], "\x00\x01 this is not RINEX \xff\n")
    p = tmp_path / "bad.21o"
    p.write_text("".join(bad), encoding="latin-1")
    f = read_rinex_obs(p)
    full = read_rinex_obs(shared(OBS3))
    assert f.n_epochs == full.n_epochs - 1
    reasons = [(r.line, r.reason) for r in f.rejects]
    assert reasons[0][0] == i6 + 1 and "bad number '12x45678.397'" in reasons[0][1]
    assert reasons[1][0] == starts[20] + 1 and "expected an epoch line" in reasons[1][1]
    assert reasons[2][0] == starts[39] + 2 and "bad epoch line" in reasons[2][1]
    # The broken epoch's 23 satellite lines are each reported, nothing else is lost.
    assert len(f.rejects) == 3 + 23
    sat = lines[i6][:3]
    want, got = full.epochs[5].sats[sat].signals, f.epochs[5].sats[sat].signals
    assert math.isnan(got["1C"].pr) and got["1C"].cp == want["1C"].cp  # only the bad value lost
    assert got["5Q"].pr == want["5Q"].pr


def test_truncated_and_corrupt_navigation_records(shared, tmp_path):
    lines = _lines(shared(NAV2))
    h = _end_of_header(lines) + 1
    # Record k spans lines h + 8k .. h + 8k + 7 in this file (GPS: 1 + 7 lines).
    bad = lines[:h + 8 * 5 + 3] + lines[h + 8 * 6:]  # record 6 loses its last 5 orbit lines
    bad[h + 8 * 2] = "XX" + bad[h + 8 * 2][2:]       # record 3: a broken PRN field
    bad = bad[:-2]                                   # the last record is cut too
    p = tmp_path / "bad.05n"
    p.write_text("".join(bad))
    f = read_rinex_nav(p)
    n_full = sum(read_rinex_nav(shared(NAV2)).records.values())
    assert sum(f.records.values()) == n_full - 3
    assert [r.line for r in f.rejects] == [h + 8 * 2 + 1, h + 8 * 5 + 1, len(bad) - 5]
    assert "bad satellite id" in f.rejects[0].reason
    assert "truncated record, 2 of 7 orbit lines" in f.rejects[1].reason
    assert "truncated record, 5 of 7" in f.rejects[2].reason


@pytest.mark.parametrize("rel", [OBS2, OBS3, NAV2, NAV3])
def test_random_mutations_never_raise(shared, tmp_path, rel):
    """Flip bytes / drop lines at random in the body: the readers report, never raise."""
    raw = bytearray(shared(rel).read_bytes())
    start = raw.index(b"END OF HEADER") + 14
    rng = random.Random(rel)
    reader = read_rinex_nav if rel in (NAV2, NAV3) else read_rinex_obs
    for trial in range(12):
        data = bytearray(raw)
        for _ in range(30):
            k = rng.randrange(start, len(data))
            data[k] = rng.choice(b"0123456789 .-+DEX>G\n\x00\xff")
        if trial % 3 == 0:
            cut = rng.randrange(start, len(data))
            data = data[:cut] + data[cut + rng.randrange(1, 400):]
        p = tmp_path / f"m{trial}"
        p.write_bytes(bytes(data))
        f = reader(p)
        for r in f.rejects:
            assert r.file == str(p) and r.line > 0 and r.reason


def test_compressed_files_are_named(tmp_path):
    crx = tmp_path / "a.21d"
    crx.write_text("1.0                 COMPACT RINEX FORMAT                    CRINEX VERS   / TYPE\n")
    with pytest.raises(ValueError, match="a.21d.*Hatanaka.*crx2rnx"):
        read_rinex_obs(crx)
    gz = tmp_path / "a.21o.gz"
    gz.write_bytes(b"\x1f\x8b\x08\x00" + bytes(100))
    with pytest.raises(ValueError, match="a.21o.gz.*gzip"):
        read_rinex_obs(gz)


def test_rinex3_event_and_cycle_slip_records_skipped(shared, tmp_path):
    lines = _lines(shared(OBS3))
    h = _end_of_header(lines) + 1
    starts = [i for i in range(h, len(lines)) if lines[i].startswith(">")]
    sat_line = lines[starts[10] + 1]
    extra = ["> 2021 03 19 12 00 10.5000000  3  2\n",
             "NEW OCCUPATION                                              MARKER NAME\n",
             "                                                            COMMENT\n",
             ">                              4  1\n",
             "an external event comment                                   COMMENT\n",
             "> 2021 03 19 12 00 10.0000000  6  1\n", sat_line]
    p = tmp_path / "events.21o"
    p.write_text("".join(lines[:starts[11]] + extra + lines[starts[11]:]))
    f = read_rinex_obs(p)
    assert f.rejects == [] and f.events == 2 and f.slip_records == 1
    full = read_rinex_obs(shared(OBS3))
    assert [e.time for e in f.epochs] == [e.time for e in full.epochs]


def test_superscript_digit_in_an_lli_column_loses_only_that_observation(shared, tmp_path):
    """Issue 19 item 5: one byte 0xB2 (latin-1 '²', which str.isdigit() accepts) in a RINEX 2
    LLI column rejected the whole file; now that phase is skipped and counted with its line."""
    lines = _lines(shared(OBS2))
    i = _end_of_header(lines) + 2          # epoch 1, first satellite (G03), L1 field
    bad = list(lines)
    bad[i] = bad[i][:14] + "\xb2" + bad[i][15:]
    bad[i + 1] = bad[i + 1][:31] + "\xb3" + bad[i + 1][32:]  # G07 C1's signal-strength column
    p = tmp_path / "lli.05o"
    p.write_text("".join(bad), encoding="latin-1")
    f, full = read_rinex_obs(p), read_rinex_obs(shared(OBS2))
    assert f.n_epochs == full.n_epochs
    assert [(r.file, r.line) for r in f.rejects] == [(str(p), i + 1), (str(p), i + 2)]
    assert "G03 L1C: damaged LLI field '²' (not a digit)" in f.rejects[0].reason
    assert "G07 C1C: damaged signal strength field '³'" in f.rejects[1].reason
    got, want = f.epochs[0].sats["G03"].signals["1C"], full.epochs[0].sats["G03"].signals["1C"]
    assert math.isnan(got.cp) and got.pr == want.pr
    assert math.isnan(f.epochs[0].sats["G07"].signals["1C"].pr)


@pytest.mark.parametrize("text", ["nan", "inf", "-Infinity", "1_000.5", "1.5E+03"])
def test_observation_fields_are_plain_decimals(shared, tmp_path, text):
    lines = _lines(shared(OBS2))
    i = _end_of_header(lines) + 2
    bad = list(lines)
    bad[i] = f"{text:>14s}" + bad[i][14:]
    p = tmp_path / "num.05o"
    p.write_text("".join(bad), encoding="latin-1")
    f = read_rinex_obs(p)
    (rej,) = f.rejects
    assert rej.line == i + 1 and f"bad number {text!r}" in rej.reason
    assert math.isnan(f.epochs[0].sats["G03"].signals["1C"].cp)


def test_rinex3_epoch_line_ending_inside_its_count_field(shared, tmp_path):
    """A RINEX 3 epoch line that ends inside its I3 satellite-count field (trailing blanks
    trimmed, or the count written a column early: '  0 2' then the line ends) is read as
    Fortran and RTKLIB read it; it was rejected, and with it every satellite of the epoch."""
    lines = _lines(shared(OBS3))
    h = _end_of_header(lines) + 1
    starts = [i for i in range(h, len(lines)) if lines[i].startswith(">")]
    bad = list(lines)
    for i in starts[:5]:  # the count (1-2 digits) one column early, the line ending there
        bad[i] = bad[i][:32] + bad[i][32:35].strip().rjust(2) + "\n"
    p = tmp_path / "short.21o"
    p.write_text("".join(bad), encoding="latin-1")
    f, full = read_rinex_obs(p), read_rinex_obs(shared(OBS3))
    assert f.rejects == [] and f.n_epochs == full.n_epochs
    assert [sorted(e.sats) for e in f.epochs[:5]] == [sorted(e.sats) for e in full.epochs[:5]]
    # still refused: a count that is not a number
    bad[starts[0]] = bad[starts[0]][:32] + " x\n"
    p.write_text("".join(bad), encoding="latin-1")
    f = read_rinex_obs(p)
    assert f.n_epochs == full.n_epochs - 1 and f.rejects[0].line == starts[0] + 1


def test_observation_types_beyond_the_count_are_named(tmp_path):
    """A header whose count says fewer types than it lists: the records are read by the count
    (RINEX, RTKLIB), and the types past it are named in the rejects, not dropped silently."""
    rec = (" 10  3  5  0  0 30.0000000  0  1G13\n"
           " 130321269.80108 101549030.34908  24799319.672 9  24799319.752 9  24799318.768 7\n"
           "        62.000          80.000\n")
    head = ("     2.11           OBSERVATION DATA    G (GPS)             RINEX VERSION / TYPE\n"
            "     {n}    L1    L2    P1    P2    C1    S1    S2            # / TYPES OF OBSERV\n"
            "  2010     3     5     0     0     0.0000000     GPS        TIME OF FIRST OBS\n"
            "                                                            END OF HEADER\n")
    p = tmp_path / "count.10o"
    p.write_text(head.format(n=6) + rec)
    f = read_rinex_obs(p)
    (rej,) = f.rejects
    assert rej.line == 2 and "beyond the header's count, not read: S2" in rej.reason
    sig = f.epochs[0].sats["G13"].signals
    assert sig["1C"].cn0 == 62.0 and "2W" in sig and math.isnan(sig["2W"].cn0)
    p.write_text(head.format(n=7) + rec)
    f = read_rinex_obs(p)
    assert f.rejects == [] and f.epochs[0].sats["G13"].signals["2W"].cn0 == 80.0


def test_writers_one_column_off_lose_no_epoch_and_no_position(tmp_path):
    """gLAB's example files put APPROX POSITION XYZ a column right of F14.4 (the position was
    lost: '1    176610.01' is no number) and write a RINEX 3 count as I2 with the clock a
    column early (the epoch was rejected with all its satellites, the clock read unsigned)."""
    sat = "G13  24799319.672 9 130321269.80108\n"
    text = ("     3.03           OBSERVATION DATA    G (GPS)             RINEX VERSION / TYPE\n"
            "   4789028.4701    176610.0133   4195017.0310               APPROX POSITION XYZ\n"
            "         0.9030         0.0000         0.0000               ANTENNA: DELTA H/E/N\n"
            "G    2 C1C L1C                                              SYS / # / OBS TYPES\n"
            "                                                            END OF HEADER\n"
            "> 2010 03 05 00 00 00.0000000  0  1      -0.123456789012\n" + sat +
            "> 2010 03 05 00 00 30.0000000  0 1      -0.123456789012\n" + sat +
            "> 2010 03 05 00 01 00.0000000  0 1\n" + sat +
            "> 2010 03 05 00 01 30.0000000  0 1x\n" + sat)
    p = tmp_path / "glab.10o"
    p.write_text(text)
    f = read_rinex_obs(p)
    assert f.header.approx_pos == (4789028.4701, 176610.0133, 4195017.031)
    assert f.header.antenna_delta_hen == (0.903, 0.0, 0.0)
    assert f.n_epochs == 3 and all(list(e.sats) == ["G13"] for e in f.epochs)
    assert [e.clock_offset_s for e in f.epochs[:2]] == [-0.123456789012] * 2
    assert math.isnan(f.epochs[2].clock_offset_s)
    assert f.epochs[1].sats["G13"].signals["1C"].pr == 24799319.672
    # a count that is no number still refuses its epoch, named by line
    assert [r.line for r in f.rejects] == [12, 13]


def test_rinex2_types_of_another_system_are_not_called_unread(tmp_path):
    """RINEX 2 lists one set of types for every system: C7 / L7 (Galileo E5b) are read for
    Galileo satellites and were reported as 'not in the model' (for GPS); a type no system
    has is still named."""
    head = ("     2.11           OBSERVATION DATA    M (MIXED)           RINEX VERSION / TYPE\n"
            "     4    C1    L1    C7    Q9                              # / TYPES OF OBSERV\n"
            "                                                            END OF HEADER\n"
            " 21 12 21  0  0  0.0000000  0  2G05E11\n"
            "  21000000.000   110000000.000                                   \n"
            "  23000000.000   120000000.000    23000001.000                   \n")
    p = tmp_path / "types.21o"
    p.write_text(head)
    f = read_rinex_obs(p)
    (rej,) = f.rejects
    assert "not in the model, ignored: Q9" in rej.reason
    assert f.epochs[0].sats["E11"].signals["7X"].pr == 23000001.0
    assert list(f.epochs[0].sats["G05"].signals) == ["1C"]


@pytest.mark.parametrize("rel", [NAV2, NAV3, "rinex4"])
def test_a_damaged_orbit_field_is_named_at_its_line(shared, tmp_path, rel):
    """A bad number on an orbit line was reported at the record's first line, up to 7 lines
    above it; now at its own line, with the record's line beside it (RINEX 2, 3 and 4)."""
    if rel == "rinex4":
        from tests.test_rinex4 import NAVS, to_rinex4

        src = tmp_path / "v4.rnx"
        to_rinex4(Path(shared(NAVS[0])), src)
        lines = src.read_text().splitlines(keepends=True)
    else:
        lines = _lines(shared(rel))
    h = _end_of_header(lines) + 1
    if rel == "rinex4":  # a record read (GPS LNAV), its '>' line named
        first = next(i for i in range(h, len(lines)) if lines[i].startswith("> EPH G")
                     and lines[i].split()[3:4] == ["LNAV"])
        k = first + 6
    else:
        first = next(i for i in range(h, len(lines)) if lines[i][:1] != " ")
        k = first + 5                      # the 5th orbit line of the first ephemeris
    bad = list(lines)
    bad[k] = bad[k][:6] + ". " + bad[k][8:]
    p = tmp_path / "orbit.rnx"
    p.write_text("".join(bad), encoding="latin-1")
    (rej,) = read_rinex_nav(p).rejects
    assert rej.line == k + 1 and f"(record of line {first + 1})" in rej.reason
    assert "could not convert" in rej.reason
