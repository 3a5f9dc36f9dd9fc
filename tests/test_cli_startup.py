"""Start-up of the ``coopland`` command line (issue 22): what ``--help`` and the log readers
import, the light name lists against the registries, and the one-BLAS-thread rule.

Timings are benchmarks/startup.py's job; these tests check the causes (imports, thread
counts), which do not depend on the machine's load."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
HEAVY = ("numpy", "numba", "scipy", "matplotlib", "pandas", "threadpoolctl", "tqdm", "pyrtcm",
         "pyubx2", "pymavlink", "gnss", "estimation", "control")


def _python(code: str, env: dict | None = None) -> subprocess.CompletedProcess:
    e = {k: v for k, v in os.environ.items() if not k.endswith("_NUM_THREADS")}
    e["PYTHONPATH"] = str(ROOT)
    e.update(env or {})
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=e,
                          cwd=ROOT, timeout=300)


def _imported_by_help(argv: list[str]) -> list[str]:
    code = ("import sys, json\n"
            "from tools.cli import main\n"
            f"try:\n    main({argv!r})\nexcept SystemExit:\n    pass\n"
            f"heavy = {HEAVY!r}\n"
            "bad = sorted(m for m in sys.modules if m.split('.')[0] in heavy or "
            "(m.startswith('tools.sim.') and m != 'tools.sim.names'))\n"
            "print(json.dumps(bad), file=sys.stderr)")
    r = _python(code)
    assert "usage" in r.stdout, r.stdout + r.stderr
    return json.loads(r.stderr.strip().splitlines()[-1])


def _commands() -> list[str]:
    from tools.cli import build_parser

    sub = next(a for a in build_parser()._actions if a.dest == "command")
    return sorted(sub.choices)


def test_top_level_help_imports_nothing_heavy():
    assert _imported_by_help(["--help"]) == []


@pytest.mark.parametrize("command", _commands())
def test_command_help_imports_nothing_heavy(command):
    """Every sub-command's parser is defined without its run-time imports (tools.cli docstring:
    how to add a command)."""
    assert _imported_by_help([command, "--help"]) == []


def test_sim_names_match_the_registries():
    from tools.sim import names
    from tools.sim.controllers import CONTROLLERS
    from tools.sim.fixedwing.scenario import FIXEDWING_SCENARIOS, PLANTS
    from tools.sim.scenarios import SCENARIOS

    assert sorted(names.QUAD_SCENARIOS) == sorted(SCENARIOS)
    assert sorted(names.FIXEDWING_SCENARIOS) == sorted(FIXEDWING_SCENARIOS)
    assert CONTROLLERS is names.CONTROLLERS and PLANTS is names.PLANTS


def test_reading_a_log_does_not_load_numba():
    """`coopland info` / `convert` on a log: the readers are numpy-only, so a small log is
    summarised without numba's 0.5-1 s load (gnss.io.crc, gnss.io.rtcm.msm)."""
    code = ("import sys\n"
            "from tools.cli import main\n"
            "rc = main(['info', 'data/sample_base.rtcm3', '--json'])\n"
            "print(rc, 'numba' in sys.modules, file=sys.stderr)")
    r = _python(code)
    assert json.loads(r.stdout)["epochs"] == 120, r.stderr
    assert r.stderr.strip().splitlines()[-1] == "0 False", r.stderr


_BLAS_THREADS = ("import numpy, json, sys\n"
                 "from threadpoolctl import threadpool_info\n"
                 "print(json.dumps([i['num_threads'] for i in threadpool_info() "
                 "if i['user_api'] == 'blas']), file=sys.stderr)")


def _blas_threads_after(prelude: str, env: dict | None = None) -> tuple[str, list[int]]:
    r = _python(prelude + "\n" + _BLAS_THREADS, env)
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 0, r.stderr
    return r.stdout.strip(), json.loads(lines[-1])


def test_blas_limited_before_numpy_loads():
    how, threads = _blas_threads_after("from tools.blas import limit_blas_threads\n"
                                       "print(limit_blas_threads())")
    assert how == "env" and threads and set(threads) == {1}


def test_blas_limited_when_numpy_already_loaded():
    how, threads = _blas_threads_after("import numpy\nfrom tools.blas import limit_blas_threads\n"
                                       "print(limit_blas_threads())")
    assert how == "runtime" and threads and set(threads) == {1}


def test_blas_threads_set_by_the_user_are_kept():
    how, threads = _blas_threads_after("from tools.blas import limit_blas_threads\n"
                                       "print(limit_blas_threads())",
                                       env={"OPENBLAS_NUM_THREADS": "2"})
    assert how == "user" and threads and set(threads) == {2}


def test_every_command_runs_with_one_blas_thread(tmp_path):
    """The limit sits in tools.cli.main, before any command: a command's solver (here `post`
    on the bundled sample, the RTK path) sees one BLAS thread without a line of its own."""
    code = ("import tools.cli.post as post\n"
            "from threadpoolctl import threadpool_info\n"
            "import sys\n"
            "run = post.run\n"
            "def spy(args):\n"
            "    rc = run(args)\n"
            "    print('BLAS', sorted({i['num_threads'] for i in threadpool_info() "
            "if i['user_api'] == 'blas'}), file=sys.stderr)\n"
            "    return rc\n"
            "post.run = spy\n"
            "from tools.cli import main\n"
            f"sys.exit(main(['post', 'data/sample_rover.rtcm3', 'data/sample_base.rtcm3', "
            f"'--no-progress', '-o', {str(tmp_path / 'x.pos')!r}]))")
    r = _python(code)
    assert r.returncode == 0, r.stderr
    assert "BLAS [1]" in r.stderr, r.stderr


def test_compile_fills_the_cache_so_the_next_run_compiles_nothing(tmp_path):
    """`coopland compile --only post` with an empty NUMBA_CACHE_DIR compiles post's kernels;
    `coopland post` afterwards compiles none (tools.jit measures both with numba's events)."""
    env = {"NUMBA_CACHE_DIR": str(tmp_path / "numba")}
    r = _python("from tools.cli import main; import sys; "
                "sys.exit(main(['compile', '--only', 'post', '--json']))", env)
    assert r.returncode == 0, r.stdout + r.stderr
    job = json.loads(r.stdout.strip().splitlines()[-1])["jobs"][0]
    assert job["job"] == "post" and job["rc"] == 0
    assert job["kernels_compiled"] > 0 and any("ambiguity" in k for k in job["kernels"])
    again = _python("import json; from tools.jit import measure; "
                    "print(json.dumps(measure(['post', 'data/sample_rover.rtcm3', "
                    f"'data/sample_base.rtcm3', '--no-progress', '-o', {str(tmp_path / 'p.pos')!r}])))",
                    env)
    rec = json.loads(again.stdout.strip().splitlines()[-1])
    assert rec["rc"] == 0 and rec["kernels_compiled"] == 0, rec
    assert "compiling numba kernels" not in again.stderr   # the first-run notice: nothing to compile


def test_compile_refuses_bad_options():
    r = _python("from tools.cli import main; import sys; sys.exit(main(['compile', '--jobs', '0']))")
    assert r.returncode == 2 and "--jobs must be >= 1" in r.stderr
    from tools.jit import compile_all

    with pytest.raises(ValueError, match="unknown warm-up"):
        compile_all(["nope"])


def test_post_kernels_compile_without_numbas_sort_and_formatted_shape_checks(tmp_path):
    """A first `coopland post` compiles the LAMBDA kernels only, not numba's quicksort nor the
    shape checks with formatted messages of array assignment (4.8 s and 1.8 s of its 13.4 s of
    compiler CPU before gnss/ambiguity/_kernels.py avoided them)."""
    code = ("import json\n"
            "from numba.core import event\n"
            "seen = set()\n"
            "class L(event.Listener):\n"
            "    def on_start(self, ev):\n"
            "        f = ev.data['dispatcher'].py_func\n"
            "        seen.add(f.__module__ + '.' + f.__qualname__)\n"
            "    def on_end(self, ev):\n"
            "        pass\n"
            "event.register('numba:compile', L())\n"
            "from tools.cli import main\n"
            "rc = main(['post', 'data/sample_rover.rtcm3', 'data/sample_base.rtcm3', '--no-progress', "
            f"'-o', {str(tmp_path / 'p.pos')!r}])\n"
            "print(json.dumps({'rc': rc, 'seen': sorted(seen)}))\n")
    r = _python(code, {"NUMBA_CACHE_DIR": str(tmp_path / "numba")})
    assert r.returncode == 0, r.stderr
    rec = json.loads(r.stdout.strip().splitlines()[-1])
    assert rec["rc"] == 0
    assert any(k.startswith("gnss.ambiguity._kernels.search") for k in rec["seen"]), rec
    heavy = [k for k in rec["seen"] if "quicksort" in k or "raise_with_shape" in k or "unicode" in k]
    assert not heavy, heavy
    # and says so first, once (tools.jit.announce_compilation): a silent first run looks hung
    assert r.stderr.count("post: compiling numba kernels into the cache first") == 1, r.stderr


def _demo_first_run(tmp_path, out: str) -> tuple[dict, str]:
    """`coopland demo` in a fresh process on tmp_path's numba cache: (tools.jit.measure's record
    with the process's kernel signatures, its stderr)."""
    code = ("import json, sys\n"
            "from tools.jit import measure, signatures\n"
            f"r = measure(['demo', '-o', {str(tmp_path / out)!r}])\n"
            "print(json.dumps({**r, 'signatures': signatures()}))\n")
    (tmp_path / "tmp").mkdir(exist_ok=True)
    r = _python(code, {"NUMBA_CACHE_DIR": str(tmp_path / "numba"), "TMPDIR": str(tmp_path / "tmp")})
    assert r.returncode == 0, r.stderr[-2000:]
    return json.loads(r.stdout.strip().splitlines()[-1]), r.stderr


def _untimed_summary(path: Path) -> dict:
    d = json.loads(path.read_text())
    return {c: {k: v for k, v in s.items() if not any(t in k for t in ("solver", "realtime", "wall", "cpu"))}
            for c, s in d.items()}


@pytest.mark.skipif((os.cpu_count() or 1) < 2, reason="the helper process needs a second CPU")
def test_a_first_demo_compiles_beside_itself_and_leaves_a_sound_cache(tmp_path):
    """On an empty cache the demo starts the tools.jit.BESIDE helper (LAMBDA's and the EKF's
    compile_kernels) and stops it when its landing is done; a second demo on that cache compiles
    nothing and lands the same; the demo asks numba's index whether the helper is needed
    (tools.jit.beside_needed: yes on an empty cache, no on that one). The helper's kernels are a subset of the demo's, one signature each, and
    it never loads the QP kernels the demo compiles itself: so two processes never write two
    signatures of one kernel into the cache at once (numba's index would take either's entry)."""
    first, err = _demo_first_run(tmp_path, "one")
    assert first["rc"] == 0 and first["kernels_compiled"] > 0, first
    assert "part of them in a second process" in err, err[-2000:]
    helpers = subprocess.run(["pgrep", "-f", "tools.jit --beside"], capture_output=True, text=True)
    assert helpers.stdout.strip() == "", helpers.stdout           # stopped by its PID
    assert list((tmp_path / "tmp").iterdir()) == []                 # and its scratch folder removed
    second, err2 = _demo_first_run(tmp_path, "two")
    assert second["kernels_compiled"] == 0, second["kernels"]
    assert "compiling numba kernels" not in err2
    assert _untimed_summary(tmp_path / "one" / "summary.json") == _untimed_summary(tmp_path / "two" / "summary.json")
    e = {k: v for k, v in os.environ.items() if not k.endswith("_NUM_THREADS")}
    e.update(PYTHONPATH=str(ROOT), NUMBA_CACHE_DIR=str(tmp_path / "numba"))
    h = subprocess.run([sys.executable, "-m", "tools.jit", "--beside", "demo"], capture_output=True, text=True,
                       env=e, cwd=ROOT, timeout=300)
    assert h.returncode == 0, h.stderr[-2000:]
    helper = json.loads(h.stdout.strip().splitlines()[-1])
    assert helper["rc"] == 0 and helper["kernels_compiled"] == 0, helper["kernels"]   # a subset of the demo's
    sigs = helper["signatures"]
    assert sigs and all(n == 1 for n in sigs.values()), sigs
    demo_only = {k for k, n in second["signatures"].items() if n > 1}
    assert demo_only and not demo_only & set(sigs), (demo_only, sigs)
    # every kernel of the helper's is one the demo runs, with the same single signature
    assert all(second["signatures"].get(k) == 1 for k in sigs), (sigs, second["signatures"])
    ask = "from tools.jit import beside_needed; print(beside_needed('demo'))"
    for cache, expected in ((tmp_path / "numba", "False"), (tmp_path / "empty", "True")):
        r = _python(ask, {"NUMBA_CACHE_DIR": str(cache)})
        assert r.returncode == 0 and r.stdout.strip() == expected, (cache, r.stdout, r.stderr[-1000:])


def test_the_compile_helper_is_refused_where_it_would_not_help(monkeypatch):
    import importlib

    from tools import jit

    with pytest.raises(ValueError, match="unknown beside warm-up"):
        jit.start_beside("nope")
    monkeypatch.setenv("COOPLAND_COMPILE_BESIDE", "0")
    assert jit.start_beside("demo") is False and jit.stop_beside() is None
    monkeypatch.delenv("COOPLAND_COMPILE_BESIDE")
    monkeypatch.setattr(jit.os, "cpu_count", lambda: 1)
    assert jit.start_beside("demo") is False
    for ref in jit.BESIDE["demo"] + jit.BESIDE_KERNELS["demo"]:   # what the helper names exists
        mod, _, attr = ref.partition(":")
        assert callable(getattr(importlib.import_module(mod), attr)), ref
