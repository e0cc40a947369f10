"""Tests of ptc_env.render: headless figures of a rollout."""

from __future__ import annotations

import os
import subprocess
import sys
import time

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from ptc_env import render as R  # noqa: E402
from ptc_env.tbg import TBG  # noqa: E402
from ptc_env.trajectory import Trajectory  # noqa: E402


def synth(
    N: int = 8,
    n: int = 3,
    t_f: float = 2.0,
    t_end: float = 3.0,
    steps: int = 600,
    *,
    seed: int = 0,
    diverged: bool = False,
) -> Trajectory:
    """A trajectory whose errors follow the TBG reference exactly (so e and H(t) e(0) coincide)."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, t_end, steps + 1)
    e0 = rng.normal(size=(N, n))
    e = TBG(n, t_f).reference(t, e0)
    xl = np.stack([np.sin(t + k) for k in range(n)], axis=1)
    x = e + xl[:, None, :]
    v = np.sin(3.0 * t[:-1, None] + np.arange(N)) * np.exp(-t[:-1, None])
    return Trajectory(
        t=t,
        x=x,
        x_leader=xl,
        e=e,
        v=v,
        rho=np.zeros_like(v),
        rewards=np.zeros_like(v),
        t_f=t_f,
        dt=float(t[1] - t[0]) if steps else 0.01,
        agents=tuple(f"follower_{i}" for i in range(N)),
        diverged=diverged,
    )


def n_colours(img: np.ndarray) -> int:
    flat = img.reshape(-1, 3).astype(np.uint32)
    return np.unique((flat[:, 0] << 16) | (flat[:, 1] << 8) | flat[:, 2]).size


def check_rgb(img: np.ndarray) -> None:
    assert isinstance(img, np.ndarray)
    assert img.dtype == np.uint8
    assert img.ndim == 3 and img.shape[2] == 3
    assert img.shape[0] > 200 and img.shape[1] > 200
    assert n_colours(img) > 50, "figure looks blank"
    assert img.std() > 5


def test_rgb_basic():
    fig = R.plot_trajectory(synth())
    img = R.figure_to_rgb(fig)
    check_rgb(img)
    # layout: n rows x 2 columns of state/error panels plus one spanning input panel
    assert len(fig.axes) == 3 * 2 + 1
    # rendering twice gives the same picture
    assert np.array_equal(img, R.figure_to_rgb(fig))


def test_agent_colours_and_legend():
    from matplotlib.collections import LineCollection

    tr = synth(N=5)
    fig = R.plot_trajectory(tr)
    legend_texts = [t.get_text() for lg in fig.legends for t in lg.get_texts()]
    assert set(tr.agents) <= set(legend_texts) and "leader" in legend_texts
    assert "TBG reference" in legend_texts
    # the same agent has the same colour in every panel; its reference a darker shade of it
    lcs = [c for ax in fig.axes for c in ax.collections if isinstance(c, LineCollection)]
    cols = [np.asarray(c.get_colors()) for c in lcs if c.get_gid() != "tbg_reference"]
    refs = [np.asarray(c.get_colors()) for c in lcs if c.get_gid() == "tbg_reference"]
    assert len(cols) >= 3 and len(refs) == tr.order
    for c in cols:
        assert c.shape[0] == tr.n_followers
        assert np.allclose(c[:, :3], cols[0][:, :3])
    for c in refs:
        assert np.allclose(c[:, :3], R.REFERENCE_SHADE * cols[0][:, :3])
        assert np.all(c[:, :3].sum(axis=1) < cols[0][:, :3].sum(axis=1))


def test_reference_and_tf_line():
    tr = synth(N=3, n=2)
    fig_ref = R.plot_trajectory(tr, reference=True)
    fig_noref = R.plot_trajectory(tr, reference=False)
    right = fig_ref.axes[2]  # first error panel (2 state panels come first)
    assert right.get_ylabel() == "$e^f_{i1}$"
    assert len(right.collections) == 2  # errors + reference
    assert len(fig_noref.axes[2].collections) == 1
    # the reference is drawn over the errors, dashed: it coincides with e here and must stay visible
    err_lc, ref_lc = right.collections
    assert ref_lc.get_gid() == "tbg_reference" and err_lc.get_gid() is None
    assert ref_lc.get_zorder() > err_lc.get_zorder()
    assert ref_lc.get_linestyle()[0][1] is not None  # a dash pattern, not solid
    # the reference drawn equals H(t) e(0) from the TBG, i.e. it coincides with e here
    ref_segs = right.collections[1].get_segments()
    for i, seg in enumerate(ref_segs):
        expect = TBG(2, tr.t_f).reference(seg[:, 0], tr.e[0])[:, i, 0]
        assert np.allclose(seg[:, 1], expect)
    # a vertical line at t_f in every panel
    for ax in fig_ref.axes:
        xs = [ln.get_xdata() for ln in ax.get_lines()]
        assert any(len(x) == 2 and np.allclose(np.asarray(x, dtype=float), tr.t_f) for x in xs), ax
    labels = {ax.get_ylabel() for ax in fig_ref.axes}
    assert {"$x_{i1}$", "$x_{i2}$", "$e^f_{i2}$", "$v_i$"} <= labels
    assert fig_ref.axes[-1].get_xlabel() == "t [s]"


def test_components_and_title():
    fig = R.plot_trajectory(synth(n=3), components=1, title="hello")
    assert len(fig.axes) == 1 * 2 + 1
    assert fig._suptitle.get_text() == "hello"
    check_rgb(R.figure_to_rgb(fig))


def test_shorter_than_tf_renders():
    tr = synth(t_f=2.0, t_end=0.7, steps=70)
    fig = R.plot_trajectory(tr)
    check_rgb(R.figure_to_rgb(fig))
    # t_f is still inside the visible window
    for ax in fig.axes:
        lo, hi = ax.get_xlim()
        assert lo <= 0.0 and hi >= tr.t_f


def test_single_sample_and_diverged_render():
    tr = synth(steps=0, t_end=0.0)
    check_rgb(R.figure_to_rgb(R.plot_trajectory(tr)))
    tr = synth(steps=200, t_end=1.0, diverged=True)
    x = tr.x.copy()
    x[150:] = np.inf
    x[120:150] = 1e30
    e = tr.e.copy()
    e[150:] = np.nan
    bad = Trajectory(**{**tr.__dict__, "x": x, "e": e})
    fig = R.plot_trajectory(bad)
    check_rgb(R.figure_to_rgb(fig))
    assert "diverged" in fig._suptitle.get_text()


def test_many_agents_render():
    tr = synth(N=200, t_end=2.5, steps=500)
    fig = R.plot_trajectory(tr)
    assert not fig.legends  # no legend for a large team
    check_rgb(R.figure_to_rgb(fig))


def test_decimation_keeps_ends_and_tf():
    t = np.linspace(0.0, 3.0, 60001)
    idx = R._decimation_indices(t, 500, 2.0)
    assert idx.size <= 502
    assert idx[0] == 0 and idx[-1] == t.size - 1
    assert np.all(np.diff(idx) > 0)
    assert np.min(np.abs(t[idx] - 2.0)) < 1e-12
    assert np.array_equal(R._decimation_indices(t[:10], 500, 2.0), np.arange(10))


def test_fast_large_trajectory():
    tr = synth(N=8, n=3, steps=60000)
    R.figure_to_rgb(R.plot_trajectory(tr, max_points=200))  # warm up imports and font caches
    t0 = time.thread_time()  # this thread's CPU time: other processes on the machine do not count
    fig = R.plot_trajectory(tr)
    img = R.figure_to_rgb(fig)
    elapsed = time.thread_time() - t0
    check_rgb(img)
    assert elapsed < 3.0, f"render took {elapsed:.2f} s of CPU"  # about 0.5 s
    segs = fig.axes[0].collections[0].get_segments()
    assert len(segs[0]) <= 2003


def test_save_figure_png(tmp_path):
    fig = R.plot_trajectory(synth(N=2, n=1))
    path = R.save_figure(fig, tmp_path / "a" / "b" / "c" / "fig.png")
    assert path == tmp_path / "a" / "b" / "c" / "fig.png"
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    assert len(data) > 10_000
    # dpi 120: the width in the IHDR chunk is figure width (inches) x 120
    width = int.from_bytes(data[16:20], "big")
    assert width == round(fig.get_figwidth() * 120)
    # str paths work too
    p2 = R.save_figure(fig, str(tmp_path / "d" / "fig2.png"))
    assert p2.exists()


def test_show_is_noop_under_agg():
    import matplotlib

    if matplotlib.get_backend().lower() != "agg":
        pytest.skip("needs the Agg backend (MPLBACKEND=Agg)")
    import matplotlib.pyplot as plt

    before = plt.get_fignums()
    fig = R.plot_trajectory(synth(N=2, n=1))
    assert R.show(fig) is None
    assert plt.get_fignums() == before


def test_import_does_not_load_matplotlib():
    code = (
        "import sys\n"
        "import ptc_env.render as R\n"
        "assert not any(m == 'matplotlib' or m.startswith('matplotlib.') for m in sys.modules), 'eager'\n"
        "import numpy as np\n"
        "from ptc_env.trajectory import Trajectory\n"
        "t = np.linspace(0, 1, 11); z = np.zeros((11, 2, 1)); v = np.zeros((10, 2))\n"
        "tr = Trajectory(t=t, x=z, x_leader=z[:, 0], e=z, v=v, rho=v, rewards=v, t_f=1.0, dt=0.1,\n"
        "                agents=('a', 'b'))\n"
        "R.figure_to_rgb(R.plot_trajectory(tr))\n"
        "assert 'matplotlib' in sys.modules\n"
        "assert 'matplotlib.pyplot' not in sys.modules, 'pyplot loaded outside show()'\n"
        "print('ok')\n"
    )
    env = dict(os.environ)
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    env["PYTHONPATH"] = root + os.pathsep + env.get("PYTHONPATH", "")
    env["MPLBACKEND"] = "Agg"
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "ok"
