"""TBGs against the paper's closed forms and their defining identities."""

from math import factorial

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ptc_env.chain import chain_matrices
from ptc_env.tbg import TBG, tbg_coefficients


def paper_h(t, t_f):
    """h_1, h_2, h_3 as printed in Section 5 of the paper."""
    s = t / t_f
    h1 = 20 * s**7 - 70 * s**6 + 84 * s**5 - 35 * s**4 + 1
    h2 = 10 * t**7 / t_f**6 - 36 * t**6 / t_f**5 + 45 * t**5 / t_f**4 - 20 * t**4 / t_f**3 + t
    h3 = 2 * t**7 / t_f**5 - 7.5 * t**6 / t_f**4 + 10 * t**5 / t_f**3 - 5 * t**4 / t_f**2 + t**2 / 2
    return np.stack([h1, h2, h3], axis=-1)


@pytest.mark.parametrize("t_f", [0.5, 1.0, 5.0, 12.0])
def test_paper_closed_forms_n3(t_f):
    t = np.linspace(0, t_f, 1001)[:-1]
    H = TBG(3, t_f).H(t)
    np.testing.assert_allclose(H[:, 0, :], paper_h(t, t_f), rtol=0, atol=1e-12 * max(1.0, t_f**2))


def test_paper_coefficients_exact():
    c = tbg_coefficients(3)
    np.testing.assert_array_equal(c[0], [1, 0, 0, 0, -35, 84, -70, 20])
    np.testing.assert_array_equal(c[1], [0, 1, 0, 0, -20, 45, -36, 10])
    np.testing.assert_array_equal(c[2], [0, 0, 0.5, 0, -5, 10, -7.5, 2])
    # n = 2 (reference notes): h1 = 1 - 10s^3 + 15s^4 - 6s^5, h2 = t(1 - 6s^2 + 8s^3 - 3s^4)
    np.testing.assert_array_equal(tbg_coefficients(2), [[1, 0, 0, -10, 15, -6], [0, 1, 0, -6, 8, -3]])
    np.testing.assert_array_equal(tbg_coefficients(1), [[1, 0, -3, 2]])


@pytest.mark.parametrize("n", range(1, 7))
def test_boundary_conditions(n):
    t_f = 3.7
    g = TBG(n, t_f)
    D0 = g.derivatives(0.0)  # (n+1, n): h_k^{(j)}(0) = [j = k-1]
    np.testing.assert_allclose(D0, np.eye(n + 1, n), atol=1e-12)
    np.testing.assert_array_equal(g.H(0.0), np.eye(n))
    # Just before t_f, h_k^{(j)} sits on a zero of order n+1-j: H (j < n) is flat to O(eps^2) and the
    # factored evaluation keeps it at rounding level; at and after t_f everything is exactly zero.
    np.testing.assert_allclose(g.H(t_f * (1 - 1e-9)), 0.0, atol=1e-12)
    assert np.all(g.derivatives(np.array([t_f, t_f + 1e-12, 2 * t_f, 1e6])) == 0.0)


@pytest.mark.parametrize("n", range(1, 7))
def test_dH_equals_AH_plus_BKt(n):
    """eq. formula_BKt, checked with an independent central difference of H."""
    t_f = 2.0
    g = TBG(n, t_f)
    A, B = chain_matrices(n)
    t = np.linspace(0.05, t_f - 0.05, 37)
    eps = 1e-6
    dH = (g.H(t + eps) - g.H(t - eps)) / (2 * eps)
    rhs = A @ g.H(t) + B[:, None] * g.K_t(t)[:, None, :]
    scale = np.abs(rhs).max()
    np.testing.assert_allclose(dH, rhs, atol=1e-6 * scale)


@pytest.mark.parametrize("n", range(1, 7))
def test_coefficients_satisfy_definition_exactly(n):
    """phi_k^{(j)}(1) = 0 for j = 0..n: checked on the polynomial coefficients."""
    c = tbg_coefficients(n)
    p = np.arange(c.shape[1])
    for j in range(n + 1):
        fall = np.array([np.prod(np.arange(q - j + 1, q + 1)) if q >= j else 0 for q in p], dtype=float)
        np.testing.assert_allclose(c @ fall, 0.0, atol=1e-9)
    for k in range(n):
        assert c[k, k] == pytest.approx(1 / factorial(k))


@settings(max_examples=60, deadline=None)
@given(
    n=st.integers(1, 5),
    t_f=st.floats(0.1, 50.0),
    frac=st.floats(0.0, 1.5),
    e0=st.lists(st.floats(-10, 10), min_size=5, max_size=5),
)
def test_reference_is_H_times_e0(n, t_f, frac, e0):
    g = TBG(n, t_f)
    e0 = np.array(e0[:n])
    t = frac * t_f
    ref = g.reference(np.array([t]), e0[None, :])[0, 0]
    np.testing.assert_allclose(ref, g.H(t) @ e0, atol=1e-9 * (1 + np.abs(e0).sum()))
    if t >= t_f:
        assert np.all(ref == 0.0)


def test_invalid_arguments():
    with pytest.raises(ValueError, match="t_f"):
        TBG(3, 0.0)
    with pytest.raises(ValueError, match="t_f"):
        TBG(3, float("nan"))
    with pytest.raises(ValueError, match="order"):
        TBG(0, 1.0)
    with pytest.raises(ValueError, match="dt"):
        TBG(3, 1.0, dt=0.0)


@pytest.mark.parametrize("n", [1, 3, 6])
@pytest.mark.parametrize("t_f, dt", [(5.0, 1e-4), (5.0, 0.05), (1.7, 7e-3)])
def test_lockstep_rows_equal_the_general_evaluation_bit_for_bit(n, t_f, dt):
    # Rows at one common time are served from two-row evaluations or, with dt, from blocks of the grid;
    # both must round exactly as rows at distinct times do (rollouts and rollout compare bit for bit).
    plain, grid = TBG(n, t_f), TBG(n, t_f, dt=dt)
    K = round(1.2 * t_f / dt)
    ks = np.unique(np.r_[0, 1, K // 2, round(t_f / dt) - 1, round(t_f / dt), K, np.arange(0, K, max(1, K // 40))])
    times = np.r_[ks * dt, 0.3 * dt, np.float32(0.61 * t_f), -dt, 2 * t_f]  # grid times, then off the grid
    for m in (n, n - 1):
        for i, t0 in enumerate(times):
            rows = np.full(8, t0)
            # distinct times (123 s is never one of them): the general path, one row each
            want = np.broadcast_to(plain.derivatives(np.r_[times, 123.0], m)[i], (8, m + 1, n))
            for g in (plain, grid):
                got = g.derivatives(rows, m)
                assert got.shape == (8, m + 1, n) and not got.flags.writeable
                assert np.array_equal(got, want), (t0, m)
                assert np.array_equal(np.signbit(got), np.signbit(want))
    rows = np.full(8, np.inf)
    assert np.array_equal(grid.derivatives(rows), plain.derivatives(np.r_[np.inf, 1.0, 2.0])[[0] * 8])
