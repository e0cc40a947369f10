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
    idx = R.decimation_indices(t, 500, 2.0)
    assert idx.size <= 502
    assert idx[0] == 0 and idx[-1] == t.size - 1
    assert np.all(np.diff(idx) > 0)
    assert np.min(np.abs(t[idx] - 2.0)) < 1e-12
    assert np.array_equal(R.decimation_indices(t[:10], 500, 2.0), np.arange(10))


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
        "import ptc_env.animation\n"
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


# ---------------------------------------------------------------- watching episodes: frames, animations


def test_plot_trajectory_labels_are_not_overlapped():
    """Every x label (``t [s]`` under the upper panels too) lies inside the figure and clear of other panels."""
    for n in (1, 2, 3):
        fig = R.plot_trajectory(synth(n=n, steps=100))
        assert_labels_clear(fig)


def assert_labels_clear(fig) -> None:
    renderer = fig.canvas.get_renderer()
    fig.canvas.draw()
    page = fig.bbox
    labelled = [ax for ax in fig.axes if ax.get_xlabel()]
    assert len(labelled) >= 3
    for ax in labelled:
        box = ax.xaxis.label.get_window_extent(renderer)
        assert page.x0 <= box.x0 and box.x1 <= page.x1 and page.y0 <= box.y0 and box.y1 <= page.y1, ax.get_xlabel()
        for other in fig.axes:
            if other is not ax:
                assert not box.overlaps(other.get_window_extent(renderer)), (ax.get_ylabel(), other.get_ylabel())
                assert not box.overlaps(other.title.get_window_extent(renderer)) or not other.get_title()


def _ring_env(render_mode: str = "rgb_array", n_followers: int = 4, **kw):
    import ptc_env

    return ptc_env.parallel_env(scenario="ring", n_followers=n_followers, dt=1e-2, render_mode=render_mode, **kw)


def _step(env, k: int, value: float = 1.0) -> None:
    for _ in range(k):
        env.step({a: np.full(1, value) for a in env.agents})


def test_env_frames_have_one_shape_and_show_progress():
    env = _ring_env()
    before_reset = env.render()  # empty axes, already the episode's frame size
    env.reset(seed=0)
    frames, times = [env.render()], [0.0]
    assert before_reset.shape == frames[0].shape and not np.array_equal(before_reset, frames[0])
    fig = env._frame.figure
    for k in (5, 50, 200):
        _step(env, k - len(env._history) + 1)
        frames.append(env.render())
        times.append(float(env.sim.t[0]))
    check_rgb(frames[-1])
    assert len({f.shape for f in frames}) == 1
    assert all(not np.array_equal(a, b) for a, b in zip(frames, frames[1:]))
    assert env._frame.figure is fig  # one figure for the whole episode
    # the time axis covers the whole episode from the first frame on
    horizon = env.config.max_steps * env.config.dt
    for ax in fig.axes:
        assert ax.get_xlim() == pytest.approx((0.0, 1.02 * horizon))
    assert np.array_equal(env.render(), frames[-1])  # drawing again changes nothing


def test_env_frame_shows_data_up_to_the_current_step_only():
    env = _ring_env()
    env.reset(seed=0)
    frame = env._sync_frame()
    for k in (1, 7, 30):
        _step(env, k - env._steps)
        env.render()
        t_now = float(env.sim.t[0])
        curves = [ln for ln in frame._dynamic if hasattr(ln, "get_xdata") and ln.get_gid() != "tbg_reference"]
        assert len(curves) == env.config.n_followers * (env.config.order + 2) + env.config.order
        for line in curves:
            xs = np.asarray(line.get_xdata(), dtype=float)
            assert xs.size == k + 1 and xs.max() == pytest.approx(t_now)
        # the followers' error norms drawn are the recorded ones, to the last sample
        e = np.array([h[3] for h in env._history])
        for i, line in enumerate(frame._a_e):
            np.testing.assert_allclose(line.get_ydata(), np.linalg.norm(e[:, i], axis=-1))
    # a new episode starts the same figure over
    env.reset(seed=1)
    env.render()
    assert frame._a_e[0].get_xdata().size == 1 and env._frame is frame


def test_env_frame_is_cheap_per_step():
    env = _ring_env()
    env.reset(seed=0)
    env.render()  # builds the figure and its background
    canvas = env._frame.figure.canvas
    full_draws = []
    draw = canvas.draw
    canvas.draw = lambda *a, **k: (full_draws.append(1), draw(*a, **k))[1]
    t0 = time.thread_time()
    for _ in range(60):
        _step(env, 1)
        env.render()
    per_frame = (time.thread_time() - t0) / 60
    # the background is redrawn only when an axis must widen; the other frames blit the curves
    assert len(full_draws) <= 10, f"{len(full_draws)} full redraws in 60 frames"
    assert per_frame < 0.1, f"{per_frame:.3f} s of CPU per rendered step"


def test_env_reference_is_the_tbg_norm():
    env = _ring_env(n_followers=3)
    env.reset(seed=0)
    env.render()
    e0 = env._history[0][3]
    for i, line in enumerate(env._frame._a_ref):
        t = np.asarray(line.get_xdata())
        assert t.min() == 0.0 and t.max() < env.t_f
        expect = np.linalg.norm(TBG(env.config.order, env.t_f).reference(t, e0)[:, i], axis=-1)
        np.testing.assert_allclose(line.get_ydata(), expect)
    assert env._frame._ax_e.get_yscale() == "log"


def test_human_mode_under_agg_does_not_crash():
    import matplotlib

    if matplotlib.get_backend().lower() != "agg":
        pytest.skip("needs the Agg backend (MPLBACKEND=Agg)")
    import matplotlib.pyplot as plt

    before = plt.get_fignums()
    env = _ring_env("human")
    env.reset(seed=0)
    while env.agents:  # step() redraws every 5% of the episode
        _step(env, 1)
    assert env.render() is None
    assert env._frame.size == len(env._history)
    env.close()
    assert env._frame is None and plt.get_fignums() == before


def test_pettingzoo_render_test_small_and_large_team():
    from pettingzoo.test import render_test

    import ptc_env

    for n in (3, 20):  # lines, then bands over the followers
        shape = _ring_env(n_followers=n).render().shape

        def make(render_mode=None, n=n):
            return ptc_env.env(scenario="ring", n_followers=n, dt=1e-2, render_mode=render_mode, max_cycles=40)

        render_test(make, custom_tests={"rgb_array": lambda img, shape=shape: img.shape == shape})


def test_env_copies_render_the_same_frame():
    import copy
    import pickle

    env = _ring_env()
    env.reset(seed=0)
    _step(env, 20)
    img = env.render()
    for twin in (copy.deepcopy(env), pickle.loads(pickle.dumps(env))):
        assert twin._frame is not env._frame
        assert np.array_equal(twin.render(), img)


def test_render_trajectory_is_the_whole_record_figure():
    env = _ring_env(n_followers=3)
    env.reset(seed=0)
    _step(env, 10)
    fig = env.render_trajectory(title="x")
    assert len(fig.axes) == 2 * env.config.order + 1 and fig._suptitle.get_text() == "x"


def gif_frames(path):
    from PIL import Image

    with Image.open(path) as im:
        frames, durations = [], []
        for k in range(im.n_frames):
            im.seek(k)
            frames.append(np.asarray(im.convert("RGB")))
            durations.append(im.info["duration"])
        return im.size, frames, durations, im.info.get("loop")


def test_animate_small_team_gif(tmp_path):
    from ptc_env import animation as A

    tr = synth(N=8, n=3, t_f=2.0, t_end=2.4, steps=3000)
    path = R.animate(tr, tmp_path / "sub" / "a8.gif", fps=10, max_frames=30, title="eight")
    assert path == tmp_path / "sub" / "a8.gif"
    size, frames, durations, loop = gif_frames(path)
    frame, td = A._frame_of_trajectory(tr, "eight", dpi=90)
    h, w = frame.render().shape[:2]
    assert size == (w, h) and abs(w - 9.6 * 90) <= 1 and len(frames) == 30 and loop == 0
    assert durations[0] == 100 and durations[-1] == round(1000 * A.HOLD_LAST_S)
    assert not np.array_equal(frames[0], frames[15]) and not np.array_equal(frames[15], frames[-1])
    check_rgb(frames[-1])
    # one line per follower in every panel, the reference one per follower too
    assert frame.lines and len(frame._a_e) == 8 and len(frame._a_ref) == 8
    ends = A._frame_ends(td, 30)
    assert ends.size == 30 and ends[-1] == td.size and np.all(np.diff(ends) > 0)
    frame.render(int(ends[10]))
    assert frame._a_v[0].get_xdata().size == ends[10]
    assert not (tmp_path / "sub" / ".a8.tmp.gif").exists()


def test_animate_many_agents_draws_bands(tmp_path):
    from ptc_env import animation as A

    tr = synth(N=200, n=2, t_f=2.0, t_end=2.4, steps=600)
    path = A.animate(tr, tmp_path / "a200.gif", max_frames=40)
    size, frames, durations, _ = gif_frames(path)
    assert len(frames) == 40 and durations[0] == 1000 / A.DEFAULT_FPS
    assert tuple(frames[0][2, 2]) == (255, 255, 255)  # the page stays white through the palette
    assert size[0] > 700 and size[1] > 400
    frame, td = A._frame_of_trajectory(tr, None, dpi=90)
    frame.render()
    ax_e = frame._ax_e
    assert ax_e.get_yscale() == "log"
    assert len(ax_e.lines) <= 3 and len(ax_e.patches) == 2  # a band and its median, not 200 lines
    norms = np.linalg.norm(tr.e, axis=-1)
    idx = np.searchsorted(tr.t, td)
    np.testing.assert_allclose(frame._a_e[2].get_ydata(), np.median(norms[idx], axis=1))
    np.testing.assert_allclose(frame._x[: td.size, 0, 4], tr.x[idx, :, 0].max(axis=1))


def test_animate_refuses_a_bad_path_or_count(tmp_path):
    from ptc_env import animation as A

    tr = synth(N=2, n=1, steps=20)
    with pytest.raises(ValueError, match=r"\.gif or \.mp4; got '\.png'"):
        R.animate(tr, tmp_path / "a.png")
    with pytest.raises(ValueError, match="no extension"):
        R.animate(tr, tmp_path / "a")
    for bad in (0, 2.5, True):
        with pytest.raises(ValueError, match="fps"):
            R.animate(tr, tmp_path / "a.gif", fps=bad)
    with pytest.raises(ValueError, match="max_frames"):
        R.animate(tr, tmp_path / "a.gif", max_frames=0)
    if ".mp4" in A.animation_formats():
        data = R.animate(tr, tmp_path / "a.mp4", max_frames=5).read_bytes()
        assert data[4:8] == b"ftyp"
    else:
        with pytest.raises(ValueError, match="'.mp4' needs ffmpeg"):
            R.animate(tr, tmp_path / "a.mp4")
    assert not list(tmp_path.iterdir()) or (tmp_path / "a.mp4").exists()


def test_cli_simulate_animate(tmp_path, capsys):
    import json

    from baselines.cli import main

    gif = tmp_path / "anim" / "smoke.gif"
    out = tmp_path / "out"
    assert main(["simulate", "--scenario", "smoke", "--out", str(out), "--animate", str(gif)]) == 0
    printed = capsys.readouterr().out
    assert f"  {gif}" in printed.split("wrote:")[1]
    size, frames, _, _ = gif_frames(gif)
    assert len(frames) >= 5 and size[0] > 700
    # verdicts print as yes / no; metrics.json keeps the numbers
    overall = next(line for line in printed.splitlines() if line.startswith("| overall"))
    header = next(line for line in printed.splitlines() if line.startswith("| agent"))
    cells = dict(zip(header.split("|"), overall.split("|")))
    assert cells[" consensus_at_tf "].strip() in ("yes", "no") and cells[" diverged "].strip() == "no"
    assert cells[" success_1e-2 "].strip() in ("yes", "no")
    summary = json.loads((out / "metrics.json").read_text())["overall"]
    assert summary["diverged"] == 0.0 and summary["consensus_at_tf"] in (0.0, 1.0)


def test_cli_simulate_animate_bad_extension(tmp_path, capsys):
    from baselines.cli import main

    out = tmp_path / "out"
    code = main(["simulate", "--scenario", "smoke", "--out", str(out), "--animate", str(tmp_path / "a.png")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1
    assert "--animate" in err[0] and ".gif or .mp4" in err[0] and "'.png'" in err[0]
    assert not (out / "trajectory.npz").exists()  # refused before the episode ran
