"""Compressed logs as archives serve them (.gz, .bz2, .zip read; .Z and Hatanaka refused with the
command that unpacks them), never framed as binary and reported as "bytes outside any frame"."""

import bz2
import gzip
import zipfile

import pytest

from gnss.io.reader import read_log
from tools.cli import main

from conftest import ROOT

OBS2 = "rtklib/rinex/07590920.05o"
ROVER = ROOT / "data" / "sample_rover.rtcm3"
CRINEX = ("1.0                 COMPACT RINEX FORMAT                    CRINEX VERS   / TYPE\n"
          "RNX2CRX ver.4.0.7                       21-Jun-19 00:00     CRINEX PROG / DATE\n")


def _same(a, b):
    assert len(a.epochs) == len(b.epochs) > 0
    assert [e.time for e in a.epochs] == [e.time for e in b.epochs]
    assert a.epochs[5].sats.keys() == b.epochs[5].sats.keys()


@pytest.mark.parametrize("kind", ["gzip", "bzip2", "zip"])
def test_gzip_bzip2_zip_rinex_read_as_the_plain_file(shared, tmp_path, kind):
    src = shared(OBS2)
    raw = src.read_bytes()
    if kind == "gzip":
        p = tmp_path / (src.name + ".gz")
        p.write_bytes(gzip.compress(raw))
    elif kind == "bzip2":
        p = tmp_path / (src.name + ".bz2")
        p.write_bytes(bz2.compress(raw))
    else:
        p = tmp_path / (src.name + ".zip")
        with zipfile.ZipFile(p, "w", zipfile.ZIP_DEFLATED) as z:
            z.writestr("sub/" + src.name, raw)
    plain, packed = read_log(src), read_log(p)
    _same(plain, packed)
    assert packed.path == str(p)
    assert packed.format == f"{kind}: {plain.format}"
    assert packed.stations[0].ecef == plain.stations[0].ecef


def test_gzipped_rtcm_keeps_its_date_from_the_name(tmp_path):
    p = tmp_path / "sample_rover.rtcm3.gz"
    p.write_bytes(gzip.compress(ROVER.read_bytes()))
    plain, packed = read_log(ROVER), read_log(p)
    _same(plain, packed)
    assert packed.format == "gzip: " + plain.format and not packed.rejects


def test_compress_and_hatanaka_are_refused_naming_the_file(tmp_path):
    z = tmp_path / "ab660270.18o.Z"
    z.write_bytes(b"\x1f\x9d\x90" + bytes(range(200)))
    with pytest.raises(ValueError, match=r"ab660270.18o.Z: Unix compress \(.Z\).*gzip -d"):
        read_log(z)
    crx = tmp_path / "york0440.15d"
    crx.write_text(CRINEX)
    with pytest.raises(ValueError, match=r"york0440.15d: Hatanaka-compressed.*crx2rnx"):
        read_log(crx)
    gz = tmp_path / "X_MO.crx.gz"
    gz.write_bytes(gzip.compress(CRINEX.encode()))
    with pytest.raises(ValueError, match=r"X_MO.crx.gz \(member X_MO.crx\): Hatanaka"):
        read_log(gz)


def test_damaged_and_many_member_archives_are_errors(tmp_path):
    gz = tmp_path / "cut.05o.gz"
    gz.write_bytes(gzip.compress(bytes(range(256)) * 400, compresslevel=0)[:5000])
    with pytest.raises(ValueError, match=r"cut.05o.gz: damaged gzip file"):
        read_log(gz)
    zp = tmp_path / "two.zip"
    with zipfile.ZipFile(zp, "w") as z:
        z.writestr("a.05o", "a")
        z.writestr("b.05n", "b")
    with pytest.raises(ValueError, match=r"two.zip: a zip archive with 2 files \(a.05o, b.05n\)"):
        read_log(zp)


def test_cli_info_and_post_read_a_gzipped_log(shared, tmp_path, capsys):
    src = shared(OBS2)
    p = tmp_path / (src.name + ".gz")
    p.write_bytes(gzip.compress(src.read_bytes()))
    nav = tmp_path / "07590920.05n.gz"
    nav.write_bytes(gzip.compress(shared("rtklib/rinex/07590920.05n").read_bytes()))
    assert main(["info", str(p)]) == 0
    out = capsys.readouterr().out
    assert "gzip: RINEX 2.10 O" in out and "observation epochs: 120" in out
    pos = tmp_path / "o.pos"
    assert main(["post", str(p), "--nav", str(nav), "--no-progress", "-o", str(pos)]) == 0
    assert "120 of 120 epochs written" in capsys.readouterr().err
    z = tmp_path / "a.18o.Z"
    z.write_bytes(b"\x1f\x9d\x90abc")
    assert main(["info", str(z)]) == 2
    err = capsys.readouterr().err
    assert "a.18o.Z: Unix compress" in err and "Traceback" not in err
