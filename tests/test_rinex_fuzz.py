"""Property test: the one-column digit fields of RINEX observation files (LLI, signal strength,
epoch flag, satellite count, PRN digits) damaged with characters that look like digits to
str.isdigit() ('²', '³', '¹'), letters, control bytes or latin-1 garbage: the readers never
raise, every reject names the file and a line, and no epoch is gained."""

import math

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from gnss.io.rinex import read_rinex_obs
from gnss.io.rinex.obs_reader import _V2_EPOCH

from conftest import SHARED

FILES = {2: SHARED / "rtklib" / "rinex" / "07590920.05o", 3: SHARED / "cssrlib" / "SEPT078M1.21O"}
TEXT = {v: p.read_text(encoding="latin-1").splitlines(keepends=True) for v, p in FILES.items() if p.exists()}
FULL = {v: read_rinex_obs(p) for v, p in FILES.items() if p.exists()}
BAD_CHARS = st.sampled_from(list("²³¹½ºª°µ×ÿ\x00\x7fAZx-+.*") + ["\u0663", "\uff11"])


def _body(lines):
    return next(i for i, ln in enumerate(lines) if "END OF HEADER" in ln) + 1


def _digit_columns(version: int, line: str) -> list[int]:
    """Columns of one-digit (or digit-group) fields in a body line."""
    if version == 3:
        if line.startswith(">"):
            return [31, 32, 33, 34]  # epoch flag, satellite count
        cols = [1, 2]  # PRN digits
        cols += [3 + 16 * j + k for j in range((len(line) - 3) // 16) for k in (14, 15)]
        return cols
    if _V2_EPOCH.match(line):  # epoch flag, satellite count, PRN digits of the satellite list
        return [28, 29, 30, 31] + [33 + 3 * k for k in range(12)] + [34 + 3 * k for k in range(12)]
    return [16 * j + k for j in range(5) for k in (14, 15)]


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                    HealthCheck.function_scoped_fixture])
@given(version=st.sampled_from(sorted(TEXT) or [2]), picks=st.lists(st.tuples(st.integers(0, 10 ** 6),
                                                                               st.integers(0, 10 ** 6), BAD_CHARS),
                                                                     min_size=1, max_size=8))
def test_damaged_digit_fields_never_raise(tmp_path, version, picks):
    if version not in TEXT:
        return
    lines = list(TEXT[version])
    start = _body(lines)
    for a, b, ch in picks:
        i = start + a % (len(lines) - start)
        line = lines[i].rstrip("\r\n")
        cols = [c for c in _digit_columns(version, line) if c < len(line)]
        if not cols:
            continue
        c = cols[b % len(cols)]
        lines[i] = line[:c] + ch + line[c + 1:] + "\n"
    p = tmp_path / f"fuzz.{version}o"
    p.write_text("".join(lines), encoding="utf-8" if any(ord(ch) > 255 for *_, ch in picks) else "latin-1")
    f = read_rinex_obs(p)  # must not raise
    assert f.n_epochs <= FULL[version].n_epochs
    for r in f.rejects:
        assert r.file == str(p) and r.line > 0 and r.reason
    for ep in f.epochs:
        for so in ep.sats.values():
            for sig in so.signals.values():
                assert sig.lli in range(10) and sig.ssi in range(10)
                assert not any(math.isinf(v) for v in (sig.pr, sig.cp, sig.dop, sig.cn0))


NAVS = [p for p in (SHARED / "rtklib" / "rinex" / "07590920.05n", SHARED / "cssrlib" / "SEPT078M.21P") if p.exists()]
NAV_TEXT = [p.read_text(encoding="latin-1").splitlines(keepends=True) for p in NAVS]


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                   HealthCheck.function_scoped_fixture])
@given(which=st.integers(0, 1), picks=st.lists(st.tuples(st.integers(0, 10 ** 6), st.integers(0, 22), BAD_CHARS),
                                                min_size=1, max_size=8))
def test_damaged_navigation_record_headers_never_raise(tmp_path, which, picks):
    """The PRN and epoch digits (columns 1-23) of navigation records."""
    from gnss.io.rinex import read_rinex_nav
    if not NAV_TEXT:
        return
    lines = list(NAV_TEXT[which % len(NAV_TEXT)])
    start = _body(lines)
    for a, c, ch in picks:
        i = start + a % (len(lines) - start)
        line = lines[i].rstrip("\r\n")
        if c < len(line):
            lines[i] = line[:c] + ch + line[c + 1:] + "\n"
    p = tmp_path / "fuzz.nav"
    p.write_text("".join(lines), encoding="utf-8")
    f = read_rinex_nav(p)  # must not raise
    for r in f.rejects:
        assert r.file == str(p) and r.line > 0 and r.reason
