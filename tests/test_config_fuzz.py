"""Property test: any TOML options file (every RtkOptions key with values of any TOML type,
unknown keys, [rtk] / [spp] tables, random bytes) is either read into options that pass their
own checks or refused with a ValueError that names the file (and the key, for a bad value):
never another exception, never a silently accepted wrong type."""

import json
import math
import re
from dataclasses import fields

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from gnss.option_checks import value_problem
from gnss.rtk import RtkOptions, load_options
from gnss.rtk.options import RANGES
from gnss.spp.solver import SPP_RANGES, SppOptions

KEYS = [f.name for f in fields(RtkOptions)]
SPP_KEYS = [f.name for f in fields(SppOptions) if f.name != "smoothing_opts"]


def toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
    if isinstance(v, int):
        return str(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    return "{" + ", ".join(f"{toml_key(k)} = {toml_value(x)}" for k, x in v.items()) + "}"


def toml_key(k: str) -> str:
    return k if re.fullmatch(r"[A-Za-z0-9_-]+", k) else json.dumps(k)


scalars = st.one_of(st.booleans(), st.integers(-10 ** 20, 10 ** 20), st.floats(allow_nan=True),
                    st.text(max_size=12), st.sampled_from(["kinematic", "off", "GRE", "fix-and-hold", "auto"]))
values = st.recursive(scalars, lambda c: st.one_of(st.lists(c, max_size=4),
                                                   st.dictionaries(st.sampled_from(["a", "b"]), c, max_size=2)),
                      max_leaves=6)
table = st.dictionaries(st.one_of(st.sampled_from(KEYS), st.sampled_from([k.replace("_", "-") for k in KEYS]),
                                  st.text(min_size=1, max_size=8)), values, max_size=5)


def _doc(tbl: dict, where: str, spp: dict) -> str:
    body = "".join(f"{toml_key(k)} = {toml_value(v)}\n" for k, v in tbl.items())
    out = ("[rtk]\n" + body) if where == "rtk" else body
    if spp:
        out += "[spp]\n" + "".join(f"{toml_key(k)} = {toml_value(v)}\n" for k, v in spp.items())
    return out


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(tbl=table, where=st.sampled_from(["top", "rtk"]),
       spp=st.dictionaries(st.sampled_from(SPP_KEYS), values, max_size=2))
def test_any_options_file_is_read_or_refused_naming_file_and_key(tmp_path, tbl, where, spp):
    p = tmp_path / "opts.toml"
    p.write_text(_doc(tbl, where, spp), encoding="utf-8")
    try:
        opt = load_options(p)
    except ValueError as e:
        msg = str(e)
        assert msg.startswith(f"{p}: "), msg
        return
    # accepted: every value given has its field's type and range
    for k, v in tbl.items():
        key = k.replace("-", "_")
        assert key in KEYS
        assert value_problem(RtkOptions, key, v, RANGES) == "", (k, v)
        got = getattr(opt, key)
        assert got == (tuple(float(x) for x in v) if key == "base_pos" else v) or (
            isinstance(v, int) and got == float(v))


@pytest.mark.parametrize("key,value,why", [
    ("elev_mask_deg", "[1, 2]", "must be a number, got a list"), ("elev_mask_deg", '"15"', "got a string"),
    ("ratio", '"three"', "got a string"), ("systems", "5", "must be a string, got an integer"),
    ("ratio", "true", "must be a number, got true/false"), ("elev_mask_deg", "95", "must be in [0, 90) deg"),
    ("elev_mask_deg", "-10", "must be in [0, 90) deg"), ("elev_mask_deg", "nan", "must be a finite number"),
    ("base_pos", "[0, 0, 0]", "0.0 km from the Earth's centre"), ("frequencies", "4", "must be in [1, 3]"),
    ("min_success", "1.5", "must be in [0, 1]"), ("mode", '"fast"', "expected one of kinematic"),
])
def test_issue_19_config_cases(tmp_path, key, value, why):
    p = tmp_path / "c.toml"
    p.write_text(f"{key} = {value}\n")
    with pytest.raises(ValueError) as e:
        load_options(p)
    assert str(e.value).startswith(f"{p}: key '{key}' = ") and why in str(e.value)


@given(data=st.binary(min_size=1, max_size=200))
@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
def test_binary_files_are_refused_naming_the_file(tmp_path, data):
    p = tmp_path / "bin.toml"
    p.write_bytes(data)
    try:
        load_options(p)
    except ValueError as e:
        assert str(e).startswith(f"{p}: ")


def test_a_real_binary_file_names_the_file_and_offset(tmp_path):
    p = tmp_path / "log.toml"
    p.write_bytes(b"ratio = 3\n\xd3\x00\x13\x3e\x00")  # an RTCM frame start pasted after a line
    with pytest.raises(ValueError, match=r"log.toml: not a TOML text file \(byte 0xd3 at offset 10"):
        load_options(p)


def test_spp_ranges_cover_the_documented_choices():
    assert value_problem(SppOptions, "iono", "iflc", SPP_RANGES) == ""
    assert "expected one of" in value_problem(SppOptions, "iono", "sbas", SPP_RANGES)


def test_a_key_given_twice_is_refused(tmp_path):
    p = tmp_path / "c.toml"
    p.write_text("elev_mask_deg = 10\nelev-mask-deg = 20\n")
    with pytest.raises(ValueError, match="'elev_mask_deg' given twice"):
        load_options(p)
