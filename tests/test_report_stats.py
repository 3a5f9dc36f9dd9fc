"""Accuracy statistics on hand-made solutions whose figures are worked out by hand below."""

import math

import numpy as np
import pytest

from gnss.geodesy import WGS84_A
from tools.report import (make_report, truth_ecef, truth_enu, truth_llh,
                          truth_trajectory)

TRUTH_ENU = (10.0, 20.0, 0.0)
# (second, status, error E, N, U [m]) - the file holds TRUTH_ENU + error.
ROWS = [
    (0, 2, 0.30, 0.40, 0.00),
    (1, 2, -0.30, 0.40, 1.20),
    (2, 1, 0.03, 0.04, 0.00),
    (3, 1, 0.00, 0.00, 0.12),     # fixed but 12 cm off: a wrong fix at the 10 cm threshold
    (4, 1, -0.03, -0.04, 0.00),
    (5, 2, 0.06, 0.08, 0.00),
    (6, 1, 0.00, 0.00, 0.00),
    (7, 5, 3.00, 4.00, 12.00),
    (10, 1, 0.00, 0.00, 0.00),    # after a 3 s gap (2 epochs missing)
]

HEADER = ("%  GPST                  e-baseline(m)  n-baseline(m)  u-baseline(m)   Q  ns   sde(m)   "
          "sdn(m)   sdu(m)  sden(m)  sdnu(m)  sdue(m) age(s)  ratio\n")


def enu_file(tmp_path, rows=ROWS, name="sol.pos", offset=(0, 0, 0), day="2024/03/01"):
    lines = [HEADER]
    for k, (s, q, e, n, u) in enumerate(rows):
        p = np.add(TRUTH_ENU, (e, n, u)) + offset
        lines.append(f"{day} 12:00:{s:06.3f} {p[0]:14.4f} {p[1]:14.4f} {p[2]:14.4f} {q:3d} "
                     f"{10 + k:3d}   0.01 0.01 0.02 0 0 0   0.00 {2.0 * k:6.1f}\n")
    path = tmp_path / name
    path.write_text("".join(lines))
    return path


def test_hand_made_enu_statistics(tmp_path):
    rep = make_report(enu_file(tmp_path), truth_enu(TRUTH_ENU), baseline_length_m=math.hypot(10, 20))
    st = rep.stats
    assert st.epochs == 9 and st.fix_epochs == 5
    assert st.fix_rate == pytest.approx(5 / 9)
    assert st.wrong_fixes == 1 and st.wrong_fix_rate == pytest.approx(1 / 5)
    assert st.ttff_s == 2.0 and st.first_fix_epoch == 3
    # fixed at s=4 -> float at 5, fixed at 6 -> single at 7; s=10 is the last epoch.
    assert st.fix_losses == 2
    assert st.gaps == 1 and st.missing_epochs == 2 and st.interval_s == 1.0
    fix = st.by_status["fix"]
    np.testing.assert_allclose(fix.rms_enu_m, [math.sqrt(2 * 0.03 ** 2 / 5), math.sqrt(2 * 0.04 ** 2 / 5),
                                               math.sqrt(0.12 ** 2 / 5)], atol=1e-9)
    np.testing.assert_allclose(fix.mean_enu_m, [0.0, 0.0, 0.024], atol=1e-9)
    # population std: sqrt(mean(u^2) - mean(u)^2)
    assert fix.std_enu_m[2] == pytest.approx(math.sqrt(0.12 ** 2 / 5 - 0.024 ** 2), abs=1e-9)
    assert fix.max_3d_m == pytest.approx(0.12, abs=1e-9)
    # horizontal errors sorted: 0 0 0 .05 .05 .1 .5 .5 5 -> median .05; p95 at rank 7.6: .5 + .6 * 4.5
    ov = st.overall
    assert ov.cep50_h_m == pytest.approx(0.05, abs=1e-9)
    assert ov.cep95_h_m == pytest.approx(3.2, abs=1e-9)
    assert ov.max_3d_m == pytest.approx(13.0, abs=1e-9)
    assert ov.max_h_m == pytest.approx(5.0, abs=1e-9)
    assert ov.mean_enu_m[0] == pytest.approx(3.06 / 9, abs=1e-9)
    assert st.by_status["float"].epochs == 3 and st.by_status["single"].epochs == 1
    assert st.by_status["float"].fraction == pytest.approx(3 / 9)
    # Length error over fixed epochs: |truth + err| - |truth|.
    errs = [np.linalg.norm(np.add(TRUTH_ENU, r[2:])) - math.hypot(10, 20) for r in ROWS if r[1] == 1]
    assert st.baseline.mean_error_m == pytest.approx(np.mean(errs), abs=1e-9)
    assert st.baseline.epochs_used == "fixed"
    # The DataFrame carries the same numbers per epoch.
    df = rep.errors
    assert len(df) == 9
    np.testing.assert_allclose(df["u_m"], [r[4] for r in ROWS], atol=1e-9)
    assert df["status_name"].tolist()[7] == "single"
    assert df["ratio"].tolist()[:3] == [0.0, 2.0, 4.0]


def test_summary_keys_and_ref_side_by_side(tmp_path):
    sol = enu_file(tmp_path)
    # The reference is 1 cm further east everywhere and lacks the last epoch.
    ref = enu_file(tmp_path, ROWS[:-1], "ref.pos", offset=(0.01, 0, 0))
    rep = make_report(sol, truth_enu(TRUTH_ENU), ref, out_dir=tmp_path / "out")
    s = rep.summary
    for key in ("epochs", "fix_rate", "wrong_fix_rate", "ttff_s", "rms_enu_m", "cep95_h_m",
                "max_3d_m", "baseline_length_error_m"):
        assert key in s and key in s["ref"]
    assert s["epochs"] == 9 and s["ref"]["epochs"] == 8
    assert s["ref"]["ttff_s"] == 2.0
    d = s["sol_minus_ref"]
    assert d["common_epochs"] == 8
    np.testing.assert_allclose(d["stats"]["mean_enu_m"], [-0.01, 0, 0], atol=1e-9)
    # baseline length error: measured - |truth| since truth is a baseline
    assert s["baseline_length_error_m"] is not None
    assert (tmp_path / "out" / "errors_ref.csv").exists()


def test_precision_without_truth(tmp_path):
    rep = make_report(enu_file(tmp_path), None)
    st = rep.stats
    assert rep.solution.truth.mode == "mean"
    assert st.wrong_fix_rate is None and rep.summary["precision_only"] is True
    fixed = np.array([r[2:] for r in ROWS if r[1] == 1])
    about_mean = fixed - fixed.mean(axis=0)
    np.testing.assert_allclose(st.by_status["fix"].rms_enu_m, np.sqrt((about_mean ** 2).mean(axis=0)),
                               atol=1e-9)
    np.testing.assert_allclose(st.by_status["fix"].mean_enu_m, 0.0, atol=1e-9)


def _equator_ecef_file(tmp_path, name, rows, fmt="week"):
    """ECEF solution near (a, 0, 0), where ENU = (dY, dZ, dX) exactly at the truth."""
    head = "%  GPST   x-ecef(m)  y-ecef(m)  z-ecef(m)   Q  ns   sdx(m) sdy(m) sdz(m) sdxy(m) sdyz(m) sdzx(m) age(s) ratio\n"
    out = [head]
    for t, q, (x, y, z) in rows:
        out.append(f"2300 {t:10.3f} {x:15.4f} {y:14.4f} {z:14.4f} {q:3d}  20  0.1 0.1 0.1 0 0 0 0.00 3.0\n")
    p = tmp_path / name
    p.write_text("".join(out))
    return p


def test_ecef_static_truth_equator_frame(tmp_path):
    rows = [(100.0, 1, (WGS84_A + 0.03, 0.01, -0.02)), (101.0, 1, (WGS84_A - 0.01, -0.02, 0.04))]
    rep = make_report(_equator_ecef_file(tmp_path, "e.pos", rows), truth_ecef([WGS84_A, 0, 0]))
    df = rep.errors
    np.testing.assert_allclose(df[["e_m", "n_m", "u_m"]].to_numpy(),
                               [[0.01, -0.02, 0.03], [-0.02, 0.04, -0.01]], atol=1e-6)
    # The same truth as latitude/longitude/height gives the same errors.
    rep2 = make_report(_equator_ecef_file(tmp_path, "e.pos", rows), truth_llh(0.0, 0.0, 0.0))
    np.testing.assert_allclose(rep2.errors["e_m"], df["e_m"], atol=1e-9)


def test_trajectory_truth_interpolated_and_unmatched(tmp_path):
    # Truth moves east (+Y at lon 0) at 1 m/s, sampled at half seconds; the solution is 1 cm east
    # of it at whole seconds; its epoch at 105 s lies beyond the truth's span.
    truth_rows = [(100.5 + k, 1, (WGS84_A, 100.5 + k, 0.0)) for k in range(4)]
    sol_rows = [(t, 1, (WGS84_A, t + 0.01, 0.0)) for t in (101.0, 102.0, 103.0, 105.0)]
    tr = truth_trajectory(_equator_ecef_file(tmp_path, "truth.pos", truth_rows))
    rep = make_report(_equator_ecef_file(tmp_path, "sol.pos", sol_rows), tr)
    assert rep.stats.epochs == 3 and rep.summary["epochs_unmatched"] == 1
    np.testing.assert_allclose(rep.errors["e_m"], 0.01, atol=1e-6)
    np.testing.assert_allclose(rep.errors[["n_m", "u_m"]].to_numpy(), 0.0, atol=1e-6)
    # Truth gaps longer than max_gap_s are not bridged.
    tr2 = truth_trajectory(_equator_ecef_file(tmp_path, "truth.pos", truth_rows), max_gap_s=0.5)
    with pytest.raises(ValueError, match="no overlapping epochs"):
        make_report(_equator_ecef_file(tmp_path, "sol.pos", sol_rows), tr2)


def test_bad_truths_give_clear_messages(tmp_path):
    sol = enu_file(tmp_path)
    with pytest.raises(ValueError, match="ENU baseline solution"):
        make_report(sol, truth_ecef([WGS84_A, 0, 0]))
    rows = [(100.0, 1, (WGS84_A, 0.0, 0.0))]
    far = truth_llh(0.0, 30.0, 0.0)     # about 3300 km away along the equator
    with pytest.raises(ValueError, match=r"truth is 33\d\d\.\d km from the solution"):
        make_report(_equator_ecef_file(tmp_path, "e.pos", rows), far)
    with pytest.raises(ValueError, match="not on the Earth's surface"):
        truth_ecef([45.0, 10.0, 100.0])
    with pytest.raises(ValueError, match="out of range"):
        truth_llh(100.0, 10.0, 0.0)
    with pytest.raises(ValueError, match="no overlapping epochs between solution"):
        make_report(sol, truth_enu(TRUTH_ENU), enu_file(tmp_path, name="late.pos", day="2024/03/02"))


def test_wrong_fix_by_baseline_length_without_truth(tmp_path):
    # No truth vector, only the length: the fixed epoch 12 cm off in height changes the length
    # by less than the threshold here, so put a 0.5 m error along the baseline direction.
    rows = list(ROWS)
    d = np.array(TRUTH_ENU) / np.linalg.norm(TRUTH_ENU) * 0.5
    rows[6] = (6, 1, *d)
    rep = make_report(enu_file(tmp_path, rows), None, baseline_length_m=math.hypot(10, 20))
    st = rep.stats
    assert st.wrong_fix_basis == "baseline length error"
    assert st.wrong_fixes == 1 and st.wrong_fix_rate == pytest.approx(1 / 5)
    # ... and with neither truth nor length there is no wrong-fix figure at all.
    rep2 = make_report(enu_file(tmp_path, rows), None)
    assert rep2.stats.wrong_fix_rate is None and rep2.stats.wrong_fix_basis is None
