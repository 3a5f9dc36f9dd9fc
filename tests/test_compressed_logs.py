"""Compressed logs as archives serve them (.gz, .bz2, .zip read; .Z and Hatanaka read with the
optional decoders of the ``rinex`` extra, refused with the command that unpacks them without),
never framed as binary and reported as "bytes outside any frame"."""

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


def _bad_z_and_crinex(tmp_path):
    """A .Z whose LZW stream is garbage and a CRINEX file cut after its first header line."""
    z = tmp_path / "ab660270.18o.Z"
    z.write_bytes(b"\x1f\x9d\x90" + bytes(range(200)))
    crx = tmp_path / "york0440.15d"
    crx.write_text(CRINEX)
    return z, crx


def test_compress_and_hatanaka_are_refused_naming_the_file(tmp_path, monkeypatch):
    import gnss.io.compressed as comp

    monkeypatch.setattr(comp, "decoder", lambda kind: None)   # the rinex extra not installed
    z, crx = _bad_z_and_crinex(tmp_path)
    with pytest.raises(ValueError, match=r"ab660270.18o.Z: Unix compress \(.Z\).*gzip -d"):
        read_log(z)
    with pytest.raises(ValueError, match=r"york0440.15d: Hatanaka-compressed.*crx2rnx"):
        read_log(crx)
    gz = tmp_path / "X_MO.crx.gz"
    gz.write_bytes(gzip.compress(CRINEX.encode()))
    with pytest.raises(ValueError, match=r"X_MO.crx.gz \(member X_MO.crx\): Hatanaka.*\[rinex\]"):
        read_log(gz)


def _need_decoders():
    from gnss.io.compressed import decoder

    if decoder("crinex") is None or decoder("compress") is None:
        pytest.skip("the rinex extra (hatanaka, ncompress) is not installed: pip install -e '.[rinex]'")


@pytest.mark.parametrize("rel", ["cssrlib/SEPT078M1.21O", OBS2])
def test_hatanaka_and_compress_read_as_the_plain_file(shared, tmp_path, rel):
    """A real RINEX 3.04 and 2.10 file Hatanaka-compressed by RNXCMP (hatanaka.rnx2crx), as
    .crx/.YYd, inside a gzip and a .Z as the archives serve them: the plain file's epochs."""
    _need_decoders()
    import hatanaka
    import ncompress

    from tests.test_rinex_roundtrip import assert_epochs_equal

    src = shared(rel)
    v2 = src.suffix.lower().endswith("o") and src.suffix[1:3].isdigit()
    crx_name = src.name[:-1] + "d" if v2 else src.stem + ".crx"
    crx = hatanaka.rnx2crx(src.read_bytes())
    files = {"crinex": tmp_path / crx_name, "gzip: crinex": tmp_path / (crx_name + ".gz"),
             "compress: crinex": tmp_path / (crx_name + ".Z"),
             "compress": tmp_path / (src.name + ".Z")}
    files["crinex"].write_bytes(crx)
    files["gzip: crinex"].write_bytes(gzip.compress(crx))
    files["compress: crinex"].write_bytes(ncompress.compress(crx))
    files["compress"].write_bytes(ncompress.compress(src.read_bytes()))
    plain = read_log(src)
    for kind, p in files.items():
        packed = read_log(p)
        assert packed.format == f"{kind}: {plain.format}", p
        assert assert_epochs_equal(plain.epochs, packed.epochs) > 1000
        assert packed.path == str(p) and not packed.rejects


def test_damaged_hatanaka_and_compress_name_the_file(tmp_path, monkeypatch):
    _need_decoders()
    import ncompress

    import gnss.io.compressed as comp

    z, crx = _bad_z_and_crinex(tmp_path)
    with pytest.raises(ValueError, match=r"ab660270.18o.Z: damaged Unix compress \(.Z\) file"):
        read_log(z)
    with pytest.raises(ValueError, match=r"york0440.15d: damaged Hatanaka-compressed RINEX.*truncated"):
        read_log(crx)
    # LZW expands without bound: the unpacked size is capped while it streams, not after
    bomb = tmp_path / "bomb.18o.Z"
    bomb.write_bytes(ncompress.compress(b"0" * 200_000))
    monkeypatch.setattr(comp, "MAX_UNPACKED", 100_000)
    with pytest.raises(ValueError, match=r"bomb.18o.Z: unpacks to more than"):
        read_log(bomb)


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
    assert "a.18o.Z: " in err and "Unix compress" in err and "Traceback" not in err
