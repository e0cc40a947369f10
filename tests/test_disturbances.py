import numpy as np
import pytest

from ptc_env.disturbances import (
    BoundedRandom,
    Constant,
    FunctionDisturbance,
    NoDisturbance,
    PaperDisturbance,
    Sinusoid,
    make_disturbance,
)


def batch_params(dist, n_followers=6, n_envs=3, seed=0):
    rng = np.random.default_rng(seed)
    per_env = [dist.sample(rng, n_followers) for _ in range(n_envs)]
    return {k: np.stack([p[k] for p in per_env], axis=1) for k in per_env[0]}


def test_paper_disturbance_is_alpha_times_one_plus_sin5t():
    d = PaperDisturbance()
    params = batch_params(d)
    assert np.all((params["alpha"] > 0) & (params["alpha"] < 1))
    t = np.array([0.0, 0.3, 2.0])
    np.testing.assert_allclose(d.value(t, params), params["alpha"] * (1 + np.sin(5 * t))[None, :], rtol=0, atol=0)


def test_sinusoid_angle_addition_equals_direct_evaluation():
    d = Sinusoid(amplitude=0.7, omega=3.0, bias=0.1)
    rng = np.random.default_rng(5)
    p = d.sample(rng, 4)
    phi = np.arctan2(p["sin_phi"], p["cos_phi"])
    t = np.linspace(0, 10, 7)
    params = {k: np.repeat(v[:, None], t.size, axis=1) for k, v in p.items()}
    direct = 0.1 + 0.7 * np.sin(3.0 * t[None, :] + phi[:, None])
    np.testing.assert_allclose(d.value(t, params), direct, atol=1e-14)


def test_bounded_random_respects_its_bound_and_is_deterministic():
    d = BoundedRandom(bound_=0.3, components=5)
    params = batch_params(d, seed=1)
    t = np.linspace(0, 50, 2001)
    values = np.stack([d.value(np.full(3, ti), params) for ti in t])
    assert np.abs(values).max() <= 0.3 and np.abs(values).max() > 0.1
    np.testing.assert_array_equal(batch_params(d, seed=1)["omega0"], params["omega0"])


def test_constant_none_and_callable():
    assert Constant(0.25).value(np.zeros(2), {}) == 0.25
    assert NoDisturbance().is_zero and make_disturbance(None).is_zero
    f = FunctionDisturbance(lambda t: np.sin(t)[:, None] * np.arange(3)[None, :])  # (B, N) from the user
    out = f.value(np.array([0.5, 1.0]), {})
    np.testing.assert_allclose(out, (np.sin([0.5, 1.0])[:, None] * np.arange(3)[None, :]).T)


def test_make_disturbance_errors():
    with pytest.raises(ValueError, match="disturbance must be one of"):
        make_disturbance("gaussian")
    with pytest.raises(ValueError, match="alpha range"):
        PaperDisturbance(alpha_low=1.0, alpha_high=0.0)
    with pytest.raises(ValueError, match="components"):
        BoundedRandom(components=0)
