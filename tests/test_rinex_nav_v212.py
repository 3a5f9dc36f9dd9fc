"""Navigation files of real archives that RINEX 2.10/2.11 readers miss: RINEX 2.12 Galileo
(teqc's type E) and QZSS (JAXA: type N, system J, 3-column 'J 1' satellite field), and FORTRAN
numbers whose three-digit exponent lost its letter (0.499063314480-269, IGS brdc3050.12n)."""

import dataclasses

import pytest

from gnss.io.reader import read_log
from gnss.io.rinex import read_rinex_nav

NAV2 = "rtklib/rinex/07590920.05n"


def _split(path):
    lines = path.read_text(encoding="latin-1").splitlines()
    end = next(i for i, ln in enumerate(lines) if "END OF HEADER" in ln)
    return lines[:end + 1], lines[end + 1:end + 9]  # header, the first 8-line record


def _fields(e):
    d = dataclasses.asdict(e)
    for k in ("sat", "source"):
        d.pop(k)
    return d


def test_letterless_three_digit_exponent_is_read(shared, tmp_path):
    src = shared(NAV2)
    head, rec = _split(src)
    ref = read_rinex_nav(src)
    lines = src.read_text(encoding="latin-1").splitlines()
    k = len(head) + 7  # the first record's last orbit line: spare fields after the fit
    assert lines[k].startswith("    5.195760000000D+05")
    lines[k] = lines[k][:22] + " 0.000000000000D+00 0.499063314480-269 0.664593648549-315"
    p = tmp_path / "brdc0920.05n"
    p.write_text("\n".join(lines) + "\n")
    f = read_rinex_nav(p)
    assert not f.rejects
    assert sum(f.records.values()) == sum(ref.records.values())


@pytest.mark.parametrize("layout", ["qzss-jaxa", "galileo-teqc"])
def test_rinex212_qzss_and_galileo_records(shared, tmp_path, layout):
    src = shared(NAV2)
    head, rec = _split(src)
    gps = read_rinex_nav(src).store.all()[0]
    assert gps.sat == "G01"
    if layout == "qzss-jaxa":
        first = f"{'2.12':>9}{'':11}N{'':19}J{'':19}RINEX VERSION / TYPE"
        body = ["J" + rec[0]] + [" " + ln for ln in rec[1:]]
        sat = "J01"
    else:
        first = f"{'2.12':>9}{'':11}E: Galileo NAV DATA{'':21}RINEX VERSION / TYPE"
        body = rec
        sat = "E01"
    p = tmp_path / "x.12n"
    p.write_text("\n".join([first] + head[1:] + body) + "\n")
    f = read_rinex_nav(p)
    assert not f.rejects and dict(f.records) == {sat[0]: 1}
    (eph,) = f.store.all()
    assert eph.sat == sat
    ref = _fields(gps)
    got = _fields(eph)
    assert got["toe"] == ref["toe"] and got["toc"] == ref["toc"]
    for k in ("sqrt_a", "e", "i0", "omega0", "omega", "m0", "af0", "af1", "crs", "cis"):
        assert got[k] == ref[k], k
    assert read_log(p).nav.all()[0].sat == sat  # and through the log reader (coopland info)


def test_a_foreign_satellite_in_a_qzss_file_is_a_rejected_record(shared, tmp_path):
    head, rec = _split(shared(NAV2))
    first = f"{'2.12':>9}{'':11}N{'':19}J{'':19}RINEX VERSION / TYPE"
    p = tmp_path / "x.12n"
    p.write_text("\n".join([first] + head[1:] + ["E" + rec[0]] + [" " + ln for ln in rec[1:]]) + "\n")
    f = read_rinex_nav(p)
    assert not f.records and "E01 in a J navigation file" in f.rejects[0].reason


def test_repeated_records_are_reported_not_silently_merged(shared, tmp_path):
    head, rec = _split(shared(NAV2))
    p = tmp_path / "rep.05n"
    p.write_text("\n".join(head + rec + rec + rec) + "\n")
    d = read_log(p)
    assert d.messages == {"RINEX nav G": 3} and len(d.nav.all()) == 1
    assert any("2 navigation records repeat one already read" in pr.reason for pr in d.problems)
