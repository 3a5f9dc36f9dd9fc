"""The RINEX observation reader's fast path (whole records of blanks, digits, signs and points)
gives exactly what the field-by-field path gives: the same epochs, signals and rejects, on the
real files in ../shared/data and on copies damaged anywhere in their observation records."""

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from gnss.io.rinex import read_rinex_obs
from gnss.io.rinex.obs_reader import RinexObsReader

from conftest import SHARED

REAL = [p for p in (SHARED / "rtklib" / "rinex" / "07590920.05o", SHARED / "rtklib" / "rinex" / "30400920.05o",
                    SHARED / "cssrlib" / "SEPT078M1.21O", SHARED / "cssrlib" / "3034078M1.21O",
                    SHARED / "geofis-ppk" / "rover_2022-02-25_13-26-06_GNSS-1.obs") if p.exists()]
DAMAGE = st.sampled_from(list("0123456789 .-+eEnaX*") + ["1.5", "--", "..", "1e3", "nan", "inf", "1_0", "²"])
# whole observation fields (F14.3 + LLI + SSI) that float() would take but RINEX does not allow
FIELDS = st.sampled_from(["     1.234e+03  ", "           nan  ", "          -inf 1", "      1_234.5 1",
                          "  123456789.12.3", "   -12345.678-1 ", "   23456.789 +  ", "        .  1  2",
                          "   23456.789  12", "  +23456.789 9 9", "         -.5 3 ", "               x"])


def _slow_only(monkeypatch):
    monkeypatch.setattr(RinexObsReader, "_put_fast", lambda self, *a, **k: False)


def _both(path, monkeypatch):
    fast = read_rinex_obs(path)
    with monkeypatch.context() as m:
        _slow_only(m)
        slow = read_rinex_obs(path)
    return fast, slow


def _assert_same(fast, slow):
    assert fast.epochs == slow.epochs
    assert fast.rejects == slow.rejects
    for a, b in zip(fast.epochs, slow.epochs):  # also the order signals were added in
        for sat in a.sats:
            assert list(a.sats[sat].signals) == list(b.sats[sat].signals)


@pytest.mark.skipif(not REAL, reason="../shared/data not present")
@pytest.mark.parametrize("path", REAL, ids=lambda p: p.name)
def test_real_files_read_the_same(path, monkeypatch):
    fast, slow = _both(path, monkeypatch)
    assert fast.n_epochs > 0
    _assert_same(fast, slow)


TEXT = {p.name: p.read_text(encoding="latin-1").splitlines(keepends=True) for p in REAL[:4:2]}


@pytest.mark.skipif(not TEXT, reason="../shared/data not present")
@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                    HealthCheck.function_scoped_fixture])
@given(name=st.sampled_from(sorted(TEXT) or ["none"]),
       picks=st.lists(st.tuples(st.integers(0, 10 ** 6), st.integers(0, 200), DAMAGE | FIELDS), min_size=1, max_size=10))
def test_damaged_records_read_the_same(tmp_path, monkeypatch, name, picks):
    lines = list(TEXT[name])
    start = next(i for i, ln in enumerate(lines) if "END OF HEADER" in ln) + 1
    for a, col, text in picks:
        i = start + a % (len(lines) - start)
        line = lines[i].rstrip("\r\n")
        if line.startswith(">") or col >= len(line):
            continue
        if len(text) == 16:  # a whole field, at a field of the record
            first = 3 if name.endswith("O") else 0
            col = first + 16 * (col % max(1, (len(line) - first) // 16))
        lines[i] = line[:col] + text + line[col + len(text):] + "\n"
    p = tmp_path / ("damaged" + ("." + name.split(".")[-1]))
    p.write_text("".join(lines), encoding="utf-8")
    _assert_same(*_both(p, monkeypatch))
