"""The options file of ``coopland post`` (and ``coopland live``): RTK options
(:class:`gnss.rtk.RtkOptions` fields) at the top level or in ``[rtk]``, SPP options
(:class:`gnss.spp.SppOptions` fields) in ``[spp]``. The keys both share (``systems``,
``elev_mask_deg``, ``tropo``) set at the top level / in ``[rtk]`` apply to SPP too, unless
``[spp]`` sets them itself. Every key is type- and range-checked (gnss.option_checks); errors
name the file, the key and the value."""

from __future__ import annotations

import os
from dataclasses import dataclass, replace

from gnss.option_checks import read_toml, table_options
from gnss.rtk.options import RtkOptions, options_from_table, rtk_table
from gnss.spp.solver import SPP_RANGES, SppOptions

SHARED_KEYS = ("systems", "elev_mask_deg", "tropo")


@dataclass(frozen=True)
class Config:
    """A read options file: the options it gives for each solver, and which keys it set."""

    path: str
    rtk: RtkOptions
    spp: SppOptions
    rtk_keys: tuple[str, ...] = ()   # RtkOptions fields the file sets
    spp_keys: tuple[str, ...] = ()   # SppOptions fields the file sets (shared keys included)

    @property
    def rtk_only_keys(self) -> tuple[str, ...]:
        """Keys that only the RTK modes use (what single-point positioning leaves aside)."""
        return tuple(k for k in self.rtk_keys if k not in SHARED_KEYS)

    @property
    def spp_table_keys(self) -> tuple[str, ...]:
        """Keys of the [spp] table (what the RTK modes leave aside)."""
        return tuple(k for k in self.spp_keys if k not in self.rtk_keys)


def load_config(path: str | os.PathLike, spp_base: SppOptions | None = None) -> Config:
    """Read an options file; ValueError naming the file, key and value for anything wrong.
    ``spp_base``: the SPP defaults the file's settings replace (the caller's mode defaults)."""
    doc = read_toml(path)
    table = rtk_table(doc, path)
    rtk = options_from_table(table, path)
    rtk_keys = tuple(k.replace("-", "_") for k in table)
    shared = {k: getattr(rtk, k) for k in SHARED_KEYS if k in rtk_keys}
    spp_kw = table_options(SppOptions, doc.get("spp", {}), SPP_RANGES, f"{path} [spp]", skip=("smoothing_opts",))
    if "smoothing_opts" in {k.replace("-", "_") for k in doc.get("spp", {})}:
        raise ValueError(f"{path} [spp]: smoothing_opts cannot be set from a file")
    try:
        spp = replace(spp_base or SppOptions(), **{**shared, **spp_kw})
    except (TypeError, ValueError) as e:
        raise ValueError(f"{path} [spp]: {e}") from None
    return Config(str(path), rtk, spp, rtk_keys, tuple(dict.fromkeys([*shared, *spp_kw])))
