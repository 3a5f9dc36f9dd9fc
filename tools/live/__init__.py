"""Live streams: ``coopland live`` and its Python API.

``LiveSession(rover=SPEC, base=SPEC, options=RtkOptions(...), outputs=[SPEC, ...])`` turns
serial / TCP / UDP / NTRIP / file byte streams into :class:`LiveSolution` s in real time
(iterator, callback or ``async for``). Modules: :mod:`.spec` (the SPEC grammar),
:mod:`.transports` and :mod:`.ntrip` (bytes in), :mod:`.pacing` (file replays),
:mod:`.reader` (reconnecting reader threads, raw logs in :mod:`.rawlog`), :mod:`.matching`
(post-processing's base epoch rule in arrival order), :mod:`.session` (its engine thread:
:mod:`.engine`), :mod:`.outputs`, :mod:`.cli`. Importing this package is light; the session
loads the solvers.
"""

from __future__ import annotations

__all__ = ["LiveSession", "LiveSolution", "LiveStatus", "SpecError", "parse_input",
           "parse_output"]


def __getattr__(name):
    if name == "LiveSession":
        from tools.live.session import LiveSession

        return LiveSession
    if name in ("LiveSolution", "LiveStatus"):
        from tools.live import status

        return getattr(status, name)
    if name in ("SpecError", "parse_input", "parse_output"):
        from tools.live import spec

        return getattr(spec, name)
    raise AttributeError(name)
