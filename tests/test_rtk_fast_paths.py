"""The RTK solver's shortcuts give bit for bit what the plain matrix forms give: the DD
ambiguity map against the per-group loop it replaced, products with +1/-1 DD rows against
the matrix products, and the conditioned state of resolve_state against the dense formulas."""

import numpy as np
import pytest

from gnss.rtk.ar import _plus_minus, dd_ambiguity_map, dd_ambiguity_pairs, resolve_state


def _map_loop(cols, group, el, nx):
    """The per-group loop dd_ambiguity_map replaced."""
    ii, rr = [], []
    for g in np.unique(group):
        idx = np.flatnonzero(group == g)
        if len(idx) < 2:
            continue
        r = idx[np.argmax(el[idx])]
        idx = idx[idx != r]
        ii.append(idx)
        rr.append(np.full(len(idx), r))
    if not ii:
        return np.zeros((0, nx)), np.zeros(0)
    ii, rr = np.concatenate(ii), np.concatenate(rr)
    T = np.zeros((len(ii), nx))
    k = np.arange(len(ii))
    T[k, cols[ii]] = 1.0
    T[k, cols[rr]] = -1.0
    return T, el[ii]


def _problem(rng, n_sd, nx):
    cols = rng.permutation(np.arange(6, nx))[:n_sd]
    group = rng.integers(0, 5, n_sd) * 3  # sparse ids, some groups single
    el = np.round(rng.uniform(0.2, 1.5, n_sd), 1)  # ties in elevation
    return cols, group, el


@pytest.mark.parametrize("seed", range(40))
def test_dd_map_matches_the_loop(seed):
    rng = np.random.default_rng(seed)
    nx = 60
    cols, group, el = _problem(rng, int(rng.integers(0, 30)), nx)
    T, e = dd_ambiguity_map(cols, group, el, nx)
    T0, e0 = _map_loop(cols, group, el, nx)
    np.testing.assert_array_equal(T, T0)
    np.testing.assert_array_equal(e, e0)


@pytest.mark.parametrize("seed", range(20))
def test_plus_minus_products_are_the_matrix_products_bit_for_bit(seed):
    rng = np.random.default_rng(seed)
    nx = 70
    cols, group, el = _problem(rng, 40, nx)
    T, _ = dd_ambiguity_map(cols, group, el, nx)
    A = rng.normal(size=(nx, nx)) * 10.0 ** rng.uniform(-6, 6, (nx, 1))
    P = A @ A.T
    x = rng.normal(size=nx) * 1e6
    ip, im = _plus_minus(T)
    assert np.array_equal(x[ip] - x[im], T @ x)
    TP = P[ip] - P[im]
    assert np.array_equal(TP, T @ P)
    assert np.array_equal(TP[:, ip] - TP[:, im], T @ P @ T.T)
    assert np.array_equal(P[:, ip] - P[:, im], P @ T.T)


def test_plus_minus_refuses_other_rows():
    assert _plus_minus(np.array([[1.0, -1.0, 0.0], [1.0, 1.0, -1.0]])) is None
    assert _plus_minus(np.array([[2.0, -1.0, 0.0]])) is None
    assert _plus_minus(np.array([[1.0, -1.0, 0.5]])) is None
    assert _plus_minus(np.zeros((0, 3))) is None
    ip, im = _plus_minus(np.array([[0.0, -1.0, 1.0]]))
    assert ip.tolist() == [2] and im.tolist() == [1]


def _resolve_dense(x, P, T, fr_Z, fr_z, off):
    C = fr_Z.T.astype(float) @ T
    z = fr_z.astype(float) + fr_Z.T.astype(float) @ off
    PC = P @ C.T
    S = C @ PC
    K = np.linalg.solve(S, PC.T).T
    xa = x + PC @ np.linalg.solve(S, z - C @ x)
    Pa = P - K @ PC.T
    return xa, 0.5 * (Pa + Pa.T)


def _fixable(seed: int, nx: int = 40):
    """A float state near integers with its DD map (3 groups of 8 single differences): (rng,
    cols, group, el, T, e, P, x); ``rng`` goes on where the state's draws stopped."""
    rng = np.random.default_rng(seed)
    cols = np.arange(6, 6 + 24)
    group = np.repeat([0, 1, 2], 8)
    el = rng.uniform(0.3, 1.5, 24)
    T, e = dd_ambiguity_map(cols, group, el, nx)
    A = rng.normal(size=(nx, nx)) * 0.02
    P = A @ A.T + np.eye(nx) * 1e-4
    x = rng.integers(-50, 50, nx).astype(float) + rng.normal(size=nx) * 0.01
    return rng, cols, group, el, T, e, P, x


@pytest.mark.parametrize("partial", [True, False])
def test_resolve_state_matches_the_dense_formulas(partial):
    _, _, _, _, T, e, P, x = _fixable(5)
    out = resolve_state(x, P, T, np.degrees(e), 3.0, False, 4, 0.0, partial)
    assert out.fixed
    Zf = np.rint(np.linalg.lstsq(T.T, out.C.T, rcond=None)[0]).astype(np.int64)  # C = Zf^T T
    np.testing.assert_array_equal(Zf.T.astype(float) @ T, out.C)
    zf = np.rint(out.z).astype(np.int64)
    xa, Pa = _resolve_dense(x, P, T, Zf, zf, np.zeros(T.shape[0]))
    if partial:  # priority order: Z_fixed selects DDs, the +1/-1 path is taken
        assert _plus_minus(out.C) is not None
    assert np.array_equal(out.x, xa) and np.array_equal(np.asarray(out.P), Pa)
    # the position/velocity block alone, as the solution and the validation read it
    head = resolve_state(x, P, T, np.degrees(e), 3.0, False, 4, 0.0, partial).P
    np.testing.assert_allclose(head[:3, :3], Pa[:3, :3], rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(head[3:6, 3:6], Pa[3:6, 3:6], rtol=1e-12, atol=1e-15)
    assert head._full is None and np.array_equal(head[:, 7], Pa[:, 7])


def test_each_nav_file_is_read_once_for_both_receivers(monkeypatch):
    """`coopland post ROVER BASE --nav N` reads N once (the rover's and the base's inputs share
    the read), and both receivers' ephemeris stores hold what reading it per receiver gave."""
    from conftest import shared_file
    import gnss.io.reader as reader
    from tools.cli.post import load_inputs

    rover, base, nav = (shared_file("cssrlib/" + n)
                        for n in ("SEPT078M1.21O", "3034078M1.21O", "SEPT078M.21P"))
    plain = [load_inputs(str(f), [str(nav)], None, False)[0] for f in (rover, base)]
    calls = []
    read = reader.read_log
    monkeypatch.setattr(reader, "read_log",
                        lambda p, **kw: calls.append(str(p)) or read(p, **kw))
    cache: dict = {}
    shared = [load_inputs(str(f), [str(nav)], None, False, cache)[0] for f in (rover, base)]
    assert calls.count(str(nav)) == 1 and len(calls) == 3

    def content(store):
        return sorted((s, k, repr(e)) for s, per in store.ephs.items() for k, e in per.items())

    for a, b in zip(plain, shared):
        assert len(a.nav) > 0 and content(a.nav) == content(b.nav)


def test_dd_pairs_are_the_rows_of_the_map():
    rng = np.random.default_rng(3)
    cols, group, el = _problem(rng, 30, 60)
    T, e = dd_ambiguity_map(cols, group, el, 60)
    plus, minus, e2 = dd_ambiguity_pairs(cols, group, el)
    assert _plus_minus(T) is not None
    np.testing.assert_array_equal(_plus_minus(T)[0], plus)
    np.testing.assert_array_equal(_plus_minus(T)[1], minus)
    np.testing.assert_array_equal(e, e2)


@pytest.mark.parametrize("partial", [True, False])
def test_resolve_state_with_known_pairs_is_bit_for_bit_the_same(partial):
    """``pm`` given (the fixer's path) or found in T: the same fixed state and constraints."""
    rng, cols, group, el, T, e, P, x = _fixable(11)
    plus, minus, _ = dd_ambiguity_pairs(cols, group, el)
    off = rng.uniform(-0.1, 0.1, T.shape[0])
    a = resolve_state(x, P, T, np.degrees(e), 3.0, False, 4, 0.0, partial, off)
    b = resolve_state(x, P, T, np.degrees(e), 3.0, False, 4, 0.0, partial, off, (plus, minus))
    assert a.fixed and b.fixed
    for f in ("x", "P", "C", "z"):
        assert np.array_equal(np.asarray(getattr(a, f)), np.asarray(getattr(b, f))), f
    if partial:  # priority order fixes a subset of the DDs: C's rows are rows of T
        assert all(any(np.array_equal(c, t) for t in T) for c in b.C)
