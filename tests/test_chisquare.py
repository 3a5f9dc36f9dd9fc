"""gnss.chisquare against scipy.stats.chi2 (the library it replaces on the solver paths)."""

import math

import pytest

from gnss.chisquare import chi2_isf, chi2_sf

scipy_stats = pytest.importorskip("scipy.stats")


@pytest.mark.parametrize("alpha", [1e-9, 1e-6, 1e-3, 1e-2, 0.05, 0.5, 0.9, 0.999])
def test_quantile_matches_scipy(alpha):
    for dof in [*range(1, 120), 0.5, 1.5, 250, 1000]:
        assert chi2_isf(alpha, dof) == pytest.approx(scipy_stats.chi2.isf(alpha, dof), rel=1e-12)


def test_survival_function_matches_scipy():
    for dof in (1, 2, 3, 7, 30, 200):
        for x in (1e-6, 0.1, 1.0, dof * 0.5, dof, dof + 1.0, 3.0 * dof, 10.0 * dof + 50.0):
            assert chi2_sf(x, dof) == pytest.approx(scipy_stats.chi2.sf(x, dof), rel=1e-11,
                                                    abs=1e-300)


def test_known_values():
    # the classic table: 1 dof at 5 %, 10 dof at 0.1 %
    assert chi2_isf(0.05, 1) == pytest.approx(3.841458820694124, rel=1e-13)
    assert chi2_isf(1e-3, 10) == pytest.approx(29.58829844507442, rel=1e-13)
    assert chi2_sf(chi2_isf(1e-3, 4), 4) == pytest.approx(1e-3, rel=1e-12)


@pytest.mark.parametrize("alpha,dof", [(0.0, 3), (1.0, 3), (-0.1, 3), (0.1, 0), (0.1, -2)])
def test_bad_arguments(alpha, dof):
    with pytest.raises(ValueError):
        chi2_isf(alpha, dof)


def test_no_scipy_on_the_solver_path():
    import subprocess
    import sys

    code = ("import sys, gnss.spp.solver, gnss.ambiguity.validate, gnss.rtk; "
            "print(any(m.startswith(('scipy.stats', 'scipy.special')) for m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "False"
    assert math.isfinite(chi2_isf(1e-3, 5))
