"""``coopland compile``: compile the numba kernels of post, sim and demo into numba's cache
once, at install time, so that their first run compiles nothing (see :mod:`tools.jit`)."""

from __future__ import annotations

import json
import time

from tools.jit import WARMUPS  # standard library only at its top level


def register(sub) -> None:
    p = sub.add_parser("compile", help="compile the numba kernels once (run after installing)",
                       description="Runs post (bundled sample), sim (one landing) and demo once, "
                                   "in parallel worker processes, so that numba compiles their "
                                   "kernels into its cache; later runs load them. A no-op when "
                                   "the cache is already filled.")
    p.add_argument("--only", action="append", choices=list(WARMUPS),
                   help="compile only the kernels of this command (repeatable; default all)")
    p.add_argument("--jobs", type=int, default=None,
                   help="worker processes (default: the number of CPUs)")
    p.add_argument("--json", action="store_true", help="print one JSON object at the end")
    p.set_defaults(func=run)


def run(args) -> int:
    from tools.jit import compile_all

    if args.jobs is not None and args.jobs < 1:
        raise ValueError(f"--jobs must be >= 1, got {args.jobs}")
    t0 = time.perf_counter()
    res = compile_all(args.only, args.jobs, progress=(lambda s: None) if args.json else print)
    wall = time.perf_counter() - t0
    if args.json:
        print(json.dumps({"wall_s": round(wall, 3), "jobs": res}))
    else:
        n = sum(r.get("kernels_compiled", 0) for r in res)
        print(f"compiled {n} kernels in {wall:.1f} s")
    return 1 if any("error" in r for r in res) else 0
