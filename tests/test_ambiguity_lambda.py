"""LAMBDA search and decorrelation against brute force, a textbook example and invariants."""

import numpy as np
import pytest

from ambiguity_helpers import brute_force, random_problem
from gnss.ambiguity import decorrelate, lambda_search

# de Jonge & Tiberius (1996) / Teunissen's classic 3-D example.
A3 = np.array([5.45, 3.10, 2.97])
Q3 = np.array([[6.290, 5.978, 0.544],
               [5.978, 6.292, 2.340],
               [0.544, 2.340, 6.288]])


@pytest.mark.parametrize("n,count,corr", [(2, 40, 0.95), (3, 30, 0.95), (4, 25, 0.95),
                                          (5, 15, 0.95), (6, 8, 0.95), (3, 20, 0.995),
                                          (4, 20, 0.995)])
def test_matches_brute_force(n, count, corr):
    rng = np.random.default_rng(100 * n + int(corr * 1000))
    checked = 0
    while checked < count:
        a, Q = random_problem(rng, n, corr=corr)
        try:
            N, d = brute_force(a, Q, m=2)
        except RuntimeError:  # box too large for enumeration: draw another problem
            continue
        r = lambda_search(a, Q, m=2)
        assert r.ok
        np.testing.assert_array_equal(r.candidates, N)
        np.testing.assert_allclose(r.sq_norms, d, rtol=1e-9, atol=1e-12)
        checked += 1


def test_three_best_match_brute_force():
    rng = np.random.default_rng(7)
    for _ in range(15):
        a, Q = random_problem(rng, 4)
        N, d = brute_force(a, Q, m=3)
        r = lambda_search(a, Q, m=3)
        np.testing.assert_array_equal(r.candidates, N)
        np.testing.assert_allclose(r.sq_norms, d, rtol=1e-9)


def test_textbook_three_dimensional_example():
    N, d = brute_force(A3, Q3, m=2)
    np.testing.assert_array_equal(N[0], [5, 3, 4])  # the value the literature gives
    r = lambda_search(A3, Q3)
    np.testing.assert_array_equal(r.candidates, N)
    np.testing.assert_allclose(r.sq_norms, d, rtol=1e-12)
    # Squared norm of [5, 3, 4] computed directly.
    e = A3 - [5, 3, 4]
    assert r.sq_norms[0] == pytest.approx(e @ np.linalg.solve(Q3, e), rel=1e-12)


def test_ltdl_reconstructs_decorrelated_covariance_and_z_is_unimodular():
    rng = np.random.default_rng(3)
    for n in (3, 8, 20):
        _, Q = random_problem(rng, n, corr=0.999)
        dec = decorrelate(Q)
        assert dec.Z.dtype == np.int64
        assert abs(round(np.linalg.det(dec.Z.astype(float)))) == 1
        Qz = dec.Z.T @ Q @ dec.Z
        np.testing.assert_allclose(dec.L.T @ np.diag(dec.D) @ dec.L, Qz,
                                   rtol=1e-9, atol=1e-9 * np.abs(Qz).max())
        np.testing.assert_allclose(np.diag(dec.L), 1.0)
        assert np.all(np.triu(dec.L, 1) == 0)
        # Integer Gauss steps leave |L_ij| <= 1/2 below the diagonal.
        assert np.all(np.abs(np.tril(dec.L, -1)) <= 0.5 + 1e-9)


def test_tracked_inverse_is_the_exact_inverse_of_z():
    """The reduction keeps Z^-1 along with Z: exactly the integer inverse, for strongly
    correlated problems that need many Gauss steps and swaps."""
    rng = np.random.default_rng(11)
    for n in (1, 2, 5, 12, 30, 45):
        for corr in (0.9, 0.999, 0.99999):
            _, Q = random_problem(rng, n, corr=corr)
            dec = decorrelate(Q)
            assert dec.Zinv.dtype == np.int64
            np.testing.assert_array_equal(dec.Zinv @ dec.Z, np.eye(n, dtype=np.int64))
            np.testing.assert_array_equal(
                dec.Zinv, np.rint(np.linalg.inv(dec.Z.astype(float))).astype(np.int64))


def test_interpreted_reduction_tracks_the_same_z_and_inverse():
    """The reduction kernel run by the interpreter (what benchmarks/lambda_ar.py times as the
    pure-numpy path) gives the compiled kernel's Z and Z^-1; Z^-1 starts as a copy of the
    permutation's transpose, never a view of Z (the two are updated apart)."""
    import gnss.ambiguity._kernels as K

    rng = np.random.default_rng(12)
    for n in (3, 9, 20):
        _, Q = random_problem(rng, n, corr=0.999)
        dec = decorrelate(Q)
        helpers = K._gauss, K._perm
        K._gauss, K._perm = K._gauss.py_func, K._perm.py_func
        try:
            L, D, perm, _ = K.ltdl.py_func(np.ascontiguousarray(Q), True)
            Z = np.ascontiguousarray(np.eye(n)[:, perm])
            Zi = Z.T.copy()
            K.reduction.py_func(L, D, Z, Zi)
        finally:
            K._gauss, K._perm = helpers
        np.testing.assert_array_equal(Z, dec.Z)
        np.testing.assert_array_equal(Zi, dec.Zinv)


def test_decorrelation_reduces_correlation_and_condition():
    rng = np.random.default_rng(4)
    _, Q = random_problem(rng, 10, corr=0.999)
    dec = decorrelate(Q)
    Qz = dec.Z.T @ Q @ dec.Z

    def max_corr(M):
        s = np.sqrt(np.diag(M))
        C = M / np.outer(s, s)
        return np.max(np.abs(C - np.diag(np.diag(C))))

    assert max_corr(Q) > 0.99
    assert max_corr(Qz) < 0.7
    assert np.linalg.cond(Qz) < np.linalg.cond(Q) / 100
    # Determinant is preserved (|det Z| = 1): product of conditional variances unchanged.
    assert np.sum(np.log(dec.D)) == pytest.approx(np.linalg.slogdet(Q)[1], rel=1e-9)


def test_textbook_example_decorrelation_volume_preserved():
    dec = decorrelate(Q3)
    assert np.prod(dec.D) == pytest.approx(np.linalg.det(Q3), rel=1e-10)
    # Ambiguity search space elongation drops: decorrelated variances are far smaller.
    assert np.max(np.diag(dec.Z.T @ Q3 @ dec.Z)) < np.min(np.diag(Q3))


def test_integer_shift_invariance():
    rng = np.random.default_rng(5)
    for n in (3, 7, 15):
        a, Q = random_problem(rng, n)
        base = lambda_search(a, Q, m=2)
        for shift in (rng.integers(-1000, 1000, n), np.full(n, 123456)):
            r = lambda_search(a + shift, Q, m=2)
            np.testing.assert_array_equal(r.candidates, base.candidates + shift)
            np.testing.assert_allclose(r.sq_norms, base.sq_norms, rtol=1e-6)


def test_exact_integer_input_gives_zero_norm():
    Q = np.array([[2.0, 1.9], [1.9, 2.0]])
    r = lambda_search(np.array([3.0, -7.0]), Q)
    np.testing.assert_array_equal(r.candidates[0], [3, -7])
    assert r.sq_norms[0] == 0.0
    assert r.sq_norms[1] > 0.0


def test_one_dimensional():
    r = lambda_search(np.array([0.3]), np.array([[1.0]]), m=3)
    np.testing.assert_array_equal(r.candidates[:, 0], [0, 1, -1])
    np.testing.assert_allclose(r.sq_norms, [0.09, 0.49, 1.69])


def test_high_dimension_best_is_no_worse_than_bootstrap_and_truth():
    # n = 40 is far beyond brute force; check ILS optimality against two feasible points.
    rng = np.random.default_rng(6)
    a, Q = random_problem(rng, 40, corr=0.99, scale=0.3)
    r = lambda_search(a, Q)
    Qi = np.linalg.inv(Q)
    for N in (np.rint(a), r.candidates[0] + np.eye(40, dtype=int)[0]):
        e = a - N
        assert r.sq_norms[0] <= e @ Qi @ e + 1e-9
    e = a - r.candidates[0]
    assert r.sq_norms[0] == pytest.approx(e @ Qi @ e, rel=1e-8)


@pytest.mark.parametrize("a,Q,msg", [
    (np.array([1.0, np.nan]), np.eye(2), "non-finite"),
    (np.array([1.0, 2.0]), np.array([[1.0, np.inf], [np.inf, 1.0]]), "non-finite"),
    (np.array([1.0, 2.0]), np.eye(3), "shape"),
    (np.array([[1.0, 2.0]]), np.eye(2), "1-D"),
    (np.array([]), np.zeros((0, 0)), "non-empty"),
    (np.array([1.0, 2.0]), np.array([[1.0, 2.0], [2.0, 1.0]]), "positive definite"),
    (np.array([1.0, 2.0]), np.array([[1.0, 0.0], [0.0, 0.0]]), "positive definite"),
    (np.array([1.0, 2.0]), np.array([[1.0, 0.5], [0.1, 1.0]]), "symmetric"),
])
def test_bad_input(a, Q, msg):
    with pytest.raises(ValueError, match=msg):
        lambda_search(a, Q)


def test_bad_candidate_count():
    with pytest.raises(ValueError, match="m"):
        lambda_search(A3, Q3, m=0)


def test_plain_and_pivoted_ltdl_kernels():
    from gnss.ambiguity import _kernels as K
    rng = np.random.default_rng(8)
    _, Q = random_problem(rng, 7, corr=0.99)
    L, D, perm, st = K.ltdl(Q, False)
    assert st == K.OK and np.array_equal(perm, np.arange(7))
    np.testing.assert_allclose(L.T @ np.diag(D) @ L, Q, rtol=1e-12, atol=1e-12)
    # Unconditioned last, fully conditioned first: D[-1] = Q[-1,-1], D[0] = 1 / (Q^-1)[0,0].
    assert D[-1] == pytest.approx(Q[-1, -1], rel=1e-14)
    assert D[0] == pytest.approx(1 / np.linalg.inv(Q)[0, 0], rel=1e-9)
    Lp, Dp, pp, st = K.ltdl(Q, True)
    assert st == K.OK and sorted(pp) == list(range(7))
    Qp = Q[np.ix_(pp, pp)]
    np.testing.assert_allclose(Lp.T @ np.diag(Dp) @ Lp, Qp, rtol=1e-10, atol=1e-12)
    assert np.prod(Dp) == pytest.approx(np.prod(D), rel=1e-9)
    # Pivoting puts the smallest diagonal entry last.
    assert Dp[-1] == pytest.approx(np.min(np.diag(Q)))


def test_kernel_sort_orders_as_numpy_nan_last_and_stable():
    """The LAMBDA kernels' own sort (numba's np.sort costs seconds of compilation): np.sort's
    order with NaN last, ties in their original order (np.argsort kind='stable')."""
    from gnss.ambiguity._kernels import _sort_nan_last

    rng = np.random.default_rng(5)
    for n in (1, 2, 3, 14, 15, 40, 101):
        x = rng.integers(0, 6, n).astype(float)  # many ties
        x[rng.random(n) < 0.2] = np.nan
        x[rng.random(n) < 0.1] = np.inf
        want = np.argsort(x, kind="stable")
        y, order = x.copy(), np.arange(n)
        _sort_nan_last(y, order)
        np.testing.assert_array_equal(order, want)
        np.testing.assert_array_equal(y, np.sort(x))
        z = x.copy()
        _sort_nan_last(z)
        np.testing.assert_array_equal(z, np.sort(x))


def test_many_candidates_come_out_sorted_by_norm():
    """m = 16 (past the 15 where numba's argsort stops being an insertion sort) against an
    enumeration of a box that provably holds the 16 best (the textbook 3-D example)."""
    m, w = 16, 6
    r = lambda_search(A3, Q3, m=m)
    assert r.ok and r.candidates.shape == (m, 3)
    assert np.all(np.diff(r.sq_norms) >= 0)
    ranges = [np.arange(np.rint(x) - w, np.rint(x) + w + 1) for x in A3]
    grid = np.stack(np.meshgrid(*ranges, indexing="ij"), -1).reshape(-1, 3)
    e = grid - A3
    d = np.einsum("ij,jk,ik->i", e, np.linalg.inv(Q3), e)
    idx = np.argsort(d, kind="stable")[:m]
    # every vector with a norm <= the 16th lies within sqrt(d16 Q_ii) of A3: inside the box
    assert np.all(np.sqrt(d[idx[-1]] * np.diag(Q3)) < w - 0.5)
    np.testing.assert_array_equal(r.candidates, grid[idx])
    np.testing.assert_allclose(r.sq_norms, d[idx], rtol=1e-9)
