"""The documentation site's generated pages: one page per benchmark task and the results page.

    python -m baselines.harness.pages                 # write docs/tasks/*.md, docs/results.md, the figures
    python -m baselines.harness.pages --animations    # also simulate one episode per task into a GIF
    python -m baselines.harness.pages --check         # exit 1 if a committed page differs from its regeneration

A task page is built from the task's definition (:func:`ptc_env.tasks.get_task`: its configuration, the
env made from it, its evaluation episodes and version) and from the shipped output files of the headline
benchmark (``<headline_dir>/<task>/summary.md`` and ``summary.json``, ``figures/``), so a page and the
shipped results cannot disagree: :func:`stale_pages` regenerates every page in memory and names the
committed files that differ. mkdocs serves only files under ``docs/``, so each task's figures are copied
into ``docs/tasks/figures/<task>/``.

:func:`write_animations` simulates one episode of each task (its first evaluation seed) with the best
scripted row of the task's shipped table (success(1e-2) first, then IQM ||e^f(t_f)||) and writes
``docs/tasks/animations/<task>.gif`` with :func:`ptc_env.render.animate`; a page shows its GIF once it
exists.

With ``readme=`` (the command's ``--readme``, default ``README.md``) the block of a README between
:data:`README_BEGIN` and :data:`README_END` is rewritten too: per task the best scripted and the best learned
row. A README without those two lines is left alone.

The scripted protocol pages (``docs/protocols/*.md``) are written by hand; each names its policies in
its front matter (``policies: [...]``), which is how a table row links to its page.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import re
import shutil
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ptc_env.metrics import markdown_table
from ptc_env.tasks import FREE_KEYS, Task, get_task, list_tasks

from .._jsonable import json_default
from .verdicts import EFFORT_RATIO, MARGIN

__all__ = [
    "HEADLINE_DIR",
    "DOCS_DIR",
    "EPISODE_GIF",
    "TASK_NOTES",
    "RESEARCH_DIR",
    "research_facts",
    "task_notes",
    "COMPACT_COLUMNS",
    "task_page",
    "tasks_index_page",
    "results_page",
    "pages",
    "figure_copies",
    "protocol_pages",
    "animation_policy",
    "write_pages",
    "write_animations",
    "stale_pages",
    "readme_results",
    "README_BEGIN",
    "README_END",
    "main",
]

HEADLINE_DIR = "benchmarks/results/headline"
DOCS_DIR = "docs"
#: The README's results block sits between these two lines (``readme=`` of :func:`write_pages`).
README_BEGIN = "<!-- results: written by python -m baselines.harness.pages -->"
README_END = "<!-- /results -->"
#: The episode the front page shows (``docs/figures/episode.gif``): (task, scripted spec, path under docs/).
EPISODE_GIF = ("consensus_nominal_v0", "tbg_sampled_robust", "figures/episode.gif")

FIGURE_ALT = "the median relative error over time, and accuracy against effort"

#: What each task tests, in words. Its numbers come from the task, the shipped files and, as ``{name}``, from
#: the outputs of the studies that chose the task's parameters (:func:`research_facts`).
TASK_NOTES: dict[str, str] = {
    "consensus_nominal_v0": (
        "The base every other task varies: the paper's directed graph (the `paper_g2` stand-in) and its "
        "eight third-order agents, random initial states, a control period with zero-order hold and "
        "exact physics, instantaneous communication (the algebraic loop of Remark 3 solved exactly) and "
        "no disturbance. It tests the prescribed-time property itself under sampling: does a protocol "
        "land on the leader at t_f and stay there, and what does it pay for it? A protocol designed for "
        "the sampled error dynamics can reach the floating-point floor here; the paper's continuous-time "
        "protocols are off by an amount of the order of the control period."
    ),
    "consensus_disturbed_v0": (
        "The nominal task with the paper's matched disturbance, an unknown bias and a sinusoid per agent. "
        "The physics is integrated by RK4 within each control period, since the disturbance varies "
        "inside it. It tests disturbance rejection: a protocol without an estimate of the disturbance "
        "cannot hold e = 0 after t_f against a disturbance of nonzero mean. The learned methods of the "
        "disturbed family are trained here."
    ),
    "consensus_delayed_v0": (
        "The nominal task with the neighbours' inputs one control step late (`comm_delay=1`): an agent "
        "acts before it knows what its neighbours apply. It tests communication delay: protocols that "
        "cancel the neighbours' inputs exactly now cancel last period's. The delay-aware protocol, the "
        "recurrent residuals and the tuned scripted row are trained or tuned here."
    ),
    "consensus_disturbed_g1_v0": (
        "Generalization to another graph: the disturbed task on the paper's undirected graph (the "
        "`paper_g1` stand-in). Learned methods are the disturbed task's models, unchanged."
    ),
    "consensus_disturbed_ring50_v0": (
        "Generalization in size and agent model: the disturbed task on an undirected ring of 50 "
        "third-order integrators. A network shared by all followers and trained with eight of them runs "
        "on any number; the disturbed task's models are evaluated unchanged."
    ),
    "consensus_disturbed_ring200_v0": (
        "Generalization in size: the disturbed task on an undirected ring of 200 third-order "
        "integrators, with the disturbed task's models unchanged."
    ),
    "consensus_disturbed_tf3_v0": (
        "Generalization in the prescribed time: the disturbed task with a shorter t_f. The disturbance "
        "keeps its frequency in seconds, so it is a different signal in normalized time t / t_f; the "
        "disturbed task's models are evaluated unchanged."
    ),
    "consensus_mismatch_v0": (
        "A broken assumption: the plant is not the model every policy uses (a smaller input gain, a "
        "larger drift, no disturbance). Planned protocols that invert the model now apply the wrong "
        "input; an estimator that models an input-gain error can absorb it. The disturbed task's models "
        "are evaluated unchanged."
    ),
    "consensus_multisine_v0": (
        "A broken assumption: a disturbance class no protocol was designed and no model was trained "
        "for, a random multisine per agent (several sines at random frequencies and phases, bounded). "
        "The disturbed task's models are evaluated unchanged."
    ),
    "consensus_delayed2_v0": (
        "Generalization in the delay: the delayed task with two control steps of delay. The delayed "
        "task's models and its tuned scripted row are evaluated unchanged."
    ),
    "consensus_dropout_v0": (
        "Packet dropouts: each link loses its message independently at each control step and the "
        "receiver keeps the last value it got; communication is otherwise instantaneous. The delayed "
        "task's models and its tuned scripted row are evaluated unchanged."
    ),
    "consensus_noisy_v0": (
        "A broken assumption: exact measurements. Every channel an agent measures (its error, every "
        "component of the chain, and so its reading of e_i(0)) carries Gaussian noise, drawn per sample "
        "from the episode's seed; the physics, the reward and the metrics use the true errors. The noise "
        "is a two-hundredth of the initial-state range, and the tolerance of success(1e-2) is of the order "
        "of the norm of one sample's noise over the eight agents: a protocol that acts on raw samples "
        "sits at the noise floor, one that averages them can go below it. Protocols whose gains grow as "
        "t → t_f amplify the noise, near t_f into inputs beyond the actuator bound; the textbook remedy is a "
        "filter on the agent's own error model (`tbg_sampled_kf`). Why σ = 0.01: on the validation episodes "
        "(`python research/noise.py`) it is the smallest of the levels swept ({noise_levels}) at which "
        "the best protocol without a filter (`linear_consensus`, the asymptotic one) fails a meaningful share "
        "of the episodes ({noise_best_fails}), while every prescribed-time protocol without a filter fails "
        "{noise_planned_fail} or more."
    ),
    "consensus_saturated_v0": (
        "A broken assumption: an actuator that delivers any input. |v_i| is bounded below what the TBG "
        "plans ask for on the upper part of the initial-state range, so in some episodes the prescribed "
        "time is out of reach and a clipped plan, whose end-game gains grow as t → t_f, ends farther from "
        "consensus than it started. It tests planning within the bound: what a protocol does with inputs "
        "it cannot apply. Why 3: unclipped, the TBG plans need more at the top of this state range; at 3 a "
        "centralized linear program over a whole episode (`python research/saturation.py`) finds a plan that "
        "lands at t_f inside the bound in only {saturation_feasible} of the validation episodes, so no controller, "
        "local or not, can succeed on every episode. The bound clips the agent's action and the solved "
        "input alike."
    ),
    "consensus_held_input_v0": (
        "A broken assumption: the input transformation u_i = (v_i − f_i) / g_i applied continuously. Here "
        "the actuator computes u_i at the sample and holds it over a control period twice as long as the "
        "disturbed task's, so f_i(x_i) and g_i(x_i) drift away from their sampled values within the "
        "period, on top of the paper's disturbance: the chain no longer sees v_i exactly. At a period of "
        "0.05 s the hold alone moves `tbg_sampled`'s error at t_f off the rounding floor by orders of "
        "magnitude (`tests/test_input_hold.py`); at "
        "0.1 s, with the disturbance, every protocol without a disturbance estimate fails, and the residual "
        "estimator of `tbg_sampled_robust` is what absorbs it (`python research/task_baselines.py`)."
    ),
    "consensus_outage_v0": (
        "A broken assumption: links that work. Each link j → i fails and recovers as a two-state chain, "
        "so a lost message is followed by more (an outage of several periods), and the receiver keeps "
        "the last value it got. With instantaneous communication the loop of Remark 3 is solved with "
        "the held values of the failed links: an agent's input reaches its neighbours' errors as "
        "something they did not plan for, for as long as the outage lasts. Why p = 0.05 and r = 0.1: outages "
        "of 10 periods (0.5 s) on average, each link down a third of the time; there the best protocol, "
        "`tbg_sampled_delay` with its end-game horizon tuned on the validation episodes, succeeds in "
        "{outage_best_succeeds} of them (`python research/task_baselines.py`)."
    ),
}

_FIELD_MEANING = {
    "e": "e_i^f(t), the local consensus error (eq. follower_error)",
    "e0": "e_i^f(0), the initial consensus error",
    "t": "the clock t [s]",
    "tau": "t / t_f",
    "neighbour_input": "Σ_j a_ij v_j of the neighbours' buffered inputs (0 with `comm_delay=0`)",
    "leader_feedforward": "b_i u_l(t)",
    "beta": "β_i = b_i + Σ_j a_ij",
    "leader_weight": "b_i",
    "disagreement": "Σ_j a_ij (x_j − x_i), the leaderless error (opt-in)",
    "leader_relative_state": "x_i − x_l (opt-in, not local)",
}


# --------------------------------------------------------------------------------------------------------
# reading the shipped files


#: the shipped outputs of the studies in ``research/`` (each regenerated by the command its README gives)
RESEARCH_DIR = Path(__file__).resolve().parents[2] / "research" / "results"
#: the prescribed-time protocols of the noise study that have no filter
_UNFILTERED = ("tbg_sampled", "tbg_sampled_robust", "prescribed_time_tvg_distributed", "tbg_linear")


def _percent(share: float) -> str:
    return f"{round(100 * share)} %"


def research_facts(research_dir: str | Path = RESEARCH_DIR) -> dict[str, str]:
    """The numbers :data:`TASK_NOTES` quote, each read from the output of the study that measured it."""
    rd = Path(research_dir)
    with open(rd / "noise" / "rows.csv", newline="") as fh:
        noise = list(csv.DictReader(fh))
    sigma = get_task("consensus_noisy_v0").make_config().measurement_noise
    fails = {r["policy"]: 1.0 - float(r["success_1e-2"]) for r in noise if float(r["sigma"]) == sigma}
    lp = [
        r
        for r in json.loads((rd / "saturation" / "summary.json").read_text())["rows"]
        if r["policy"] == "bounded plan exists"
    ]
    pick = json.loads((rd / "task_baselines" / "picks.json").read_text())["consensus_outage_v0"]["policy"]
    with open(rd / "task_baselines" / "consensus_outage_v0.csv", newline="") as fh:
        outage = {r["policy"]: float(r["success_1e-2"]) for r in csv.DictReader(fh)}
    return {
        "noise_levels": ", ".join(sorted({r["sigma"] for r in noise}, key=float)),
        "noise_best_fails": _percent(fails["linear_consensus"]),
        "noise_planned_fail": _percent(min(fails[p] for p in _UNFILTERED)),
        "saturation_feasible": _percent(lp[0]["success_1e-2"]),
        "outage_best_succeeds": _percent(outage[pick]),
    }


def task_notes(name: str, research_dir: str | Path = RESEARCH_DIR) -> str:
    """:data:`TASK_NOTES` of ``name`` with its ``{fact}`` fields filled from :func:`research_facts`."""
    text = TASK_NOTES.get(name, get_task(name).description)
    if "{" not in text:
        return text
    facts = research_facts(research_dir)
    return re.sub(r"\{(\w+)\}", lambda m: facts[m.group(1)], text)


def _split_row(line: str) -> list[str]:
    """The cells of a Markdown table row whose cells are separated by ' | ' (a cell may hold a bare '|')."""
    inner = line.strip()
    inner = inner[1:] if inner.startswith("|") else inner
    inner = inner[:-1] if inner.endswith("|") else inner
    return [c.strip().replace("\\|", "|") for c in inner.split(" | ")]  # cells as text: the writer escapes


def _summary(headline_dir: Path, name: str) -> dict[str, Any]:
    """The caption, header, rows (cell strings) and JSON rows of a task's shipped summary."""
    from ..rl.run_folder import RunFileError
    from .benchmark import read_summary

    folder = headline_dir / name
    text = (folder / "summary.md").read_text(encoding="utf-8", errors="replace")
    lines = text.splitlines()
    caption = "\n".join(ln for ln in lines if ln.strip() and not ln.startswith("|")).strip()
    table = [ln for ln in lines if ln.startswith("|")]
    if len(table) < 2:
        raise RunFileError(f"{folder / 'summary.md'}: no Markdown table (a header and its alignment row); "
                           "expected the summary of ptc-env evaluate --task")  # fmt: skip
    header = _split_row(table[0])
    align = [c.strip() for c in table[1].strip().strip("|").split("|")]
    rows = [_split_row(ln) for ln in table[2:]]
    for r in rows:
        if len(r) != len(header):
            raise RunFileError(f"{folder / 'summary.md'}: a row has {len(r)} cells, the header {len(header)}")
    data = read_summary(folder / "summary.json")
    return {
        "caption": caption,
        "header": header,
        "align": align,
        "rows": rows,
        "json": data["rows"],
        "task": data["task"],
    }


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def _table(header: Sequence[str], align: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    out = ["| " + " | ".join(_cell(h) for h in header) + " |", "|" + "|".join(align) + "|"]
    out += ["| " + " | ".join(_cell(c) for c in r) + " |" for r in rows]
    return "\n".join(out)


def protocol_pages(docs_dir: str | Path = DOCS_DIR) -> dict[str, str]:
    """``{policy: page}`` from the front matter (``policies: [a, b]``) of ``docs/protocols/*.md``, pages
    relative to ``docs_dir``; a policy named on two pages raises ``ValueError``."""
    out: dict[str, str] = {}
    for page in sorted((Path(docs_dir) / "protocols").glob("*.md")):
        names = _front_matter_policies(page.read_text())
        for name in names:
            if name in out:
                raise ValueError(f"policy {name!r} is on two protocol pages: {out[name]} and protocols/{page.name}")
            out[name] = f"protocols/{page.name}"
    return out


def _front_matter_policies(text: str) -> list[str]:
    m = re.match(r"^---\n(.*?)\n---\n", text, re.S)
    if not m:
        return []
    for line in m.group(1).splitlines():
        key, _, value = line.partition(":")
        if key.strip() == "policies":
            return [v.strip().strip("'\"`") for v in value.strip().strip("[]").split(",") if v.strip()]
    return []


def _recorded(task: Task) -> dict[str, Any]:
    """``task.as_dict()`` as a result file records it (objects by their ``repr``)."""
    return json.loads(json.dumps(task.as_dict(), default=json_default))


def _best_scripted(summary: dict[str, Any]) -> dict[str, Any]:
    """The strongest scripted row of the shipped test table by the primary metric (:mod:`.verdicts`' order:
    success(1e-2), then IQM ||e^f(t_f)||): the one a task's animation shows at its best."""
    from .verdicts import strongest_scripted

    return dict(strongest_scripted([r for r in summary["json"] if r["kind"] == "scripted"], "1e-2"))


def animation_policy(name: str, headline_dir: str | Path = HEADLINE_DIR) -> str:
    """The scripted spec a task's animation runs: the best scripted row of its shipped table."""
    return _best_scripted(_summary(Path(headline_dir), name))["spec"]


# --------------------------------------------------------------------------------------------------------
# describing a task


def _num(x: float) -> str:
    """``1e6`` rather than ``1e+06``."""
    return re.sub(r"e\+?(-?)0*(\d)", r"e\1\2", f"{x:g}")


def _sci(x: float) -> str:
    """A tolerance as the metrics name it: ``1e-2``."""
    return re.sub(r"e\+?(-?)0*(\d)", r"e\1\2", f"{x:.0e}")


def _vec(v: Any) -> str:
    return "[" + ", ".join(_num(float(a)) for a in np.asarray(v).reshape(-1)) + "]"


def _graph_text(cfg: Any) -> str:
    g = cfg.graph
    A = np.asarray(g.to_dense() if g.is_sparse else g.adjacency)
    b = np.asarray(g.leader_weights)
    kind = "undirected" if g.is_undirected else "directed"
    pinned = ", ".join(f"{i + 1}" for i in np.flatnonzero(b))
    head = f"`{g.name}`: {kind}, {g.n_followers} followers, the leader heard by follower(s) {pinned}"
    if g.n_followers <= 10:
        if g.is_undirected:
            pairs = [f"{i + 1}–{j + 1}" for i in range(A.shape[0]) for j in range(i + 1, A.shape[1]) if A[i, j]]
            return f"{head}; edges {', '.join(pairs)}"
        arrows = [f"{i + 1} ← {j + 1}" for i in range(A.shape[0]) for j in range(A.shape[1]) if A[i, j]]
        return f"{head}; links (i ← j: i hears j) {', '.join(arrows)}"
    degree = sorted({int(d) for d in np.count_nonzero(A, axis=1)})
    return f"{head}; every follower hears {' or '.join(map(str, degree))} neighbours"


def _agents_text(cfg: Any) -> str:
    names = {
        "paper": "the paper's (followers 1, 3, 5, 7: f = x1 x2 sin x3 + 0.1 x1 x3, g = −2; 2, 4, 6, 8: f = 0, g = 1)",
        "integrator": "third-order integrators (f = 0, g = 1)" if cfg.order == 3 else "integrators (f = 0, g = 1)",
    }
    text = names.get(cfg.agents.name, f"`{cfg.agents.name}`")
    if cfg.plant is not None:
        text += f"; the plant differs from this model: `{cfg.plant.name}`"
        m = cfg.plant.models[0]
        f_scale, g_scale = getattr(m.f, "scale", None), getattr(m.g, "scale", None)
        if f_scale is not None and g_scale is not None:
            text += f" (the plant's drift {_num(f_scale)} f_i, its input gain {_num(g_scale)} g_i)"
    return text


def _disturbance_text(cfg: Any) -> str:
    d = cfg.disturbance
    kind = type(d).__name__
    if kind == "NoDisturbance":
        return "none (ρ_i = 0)"
    if kind == "PaperDisturbance":
        return (
            f"the paper's, ρ_i(t) = α_i (1 + sin {_num(d.omega)}t), α_i ~ U({_num(d.alpha_low)}, "
            f"{_num(d.alpha_high)}) per agent and episode"
        )
    if kind == "BoundedRandom":
        return (
            f"a random multisine, ρ_i(t) = ({_num(d.bound_)} / {d.components}) Σ_c sin(ω_ic t + φ_ic) with "
            f"ω_ic ~ U(0, {_num(d.omega_max)}) rad/s and φ_ic ~ U(0, 2π) per agent and episode "
            f"(|ρ_i| ≤ {_num(d.bound_)})"
        )
    return f"`{d!r}`"


def _physics_text(cfg: Any) -> str:
    integ = {
        "exact": "exact zero-order hold (the chain's closed-form solution over the period)",
        "rk4": "RK4",
        "euler": "forward Euler",
    }.get(cfg.integrator, cfg.integrator)
    if cfg.substeps > 1:
        return f"{integ} with {cfg.substeps} substeps per control period (h = {_num(cfg.dt / cfg.substeps)} s)"
    return integ


def _comm_text(cfg: Any) -> str:
    d = cfg.comm_delay
    if d == 0:
        text = "instantaneous (`comm_delay=0`: the algebraic loop of Remark 3 solved exactly each step)"
    else:
        steps = f"{d} control step{'s' if d > 1 else ''}"
        text = f"the neighbours' inputs {steps} ({_num(d * cfg.dt)} s) late (`comm_delay={d}`)"
    if cfg.comm_dropout and cfg.comm_recovery is not None:
        p, r = cfg.comm_dropout, cfg.comm_recovery
        text += (
            f"; persistent outages: a working link j → i fails with probability {_num(p)} at each control step "
            f"and a failed one delivers again with probability {_num(r)} (`comm_dropout={_num(p)}`, "
            f"`comm_recovery={_num(r)}`: outages of {_num(1 / r)} steps on average, each link down a share "
            f"{_num(round(p / (p + r), 3))} of the time), the receiver keeping the last value it got"
        )
    elif cfg.comm_dropout:
        text += (
            f"; each link j → i loses its message with probability {_num(cfg.comm_dropout)} at each control "
            f"step (`comm_dropout={_num(cfg.comm_dropout)}`), the receiver keeping the last value it got"
        )
    return text


def _sensing_text(cfg: Any) -> str:
    if not cfg.measurement_noise:
        return "exact"
    sigma = _num(cfg.measurement_noise)
    channels = "e_i (every component) and so e_i(0)"
    if cfg.comm_delay >= 1:
        channels += ", and the received Σ_j a_ij v_j"
    return (
        f"Gaussian noise of standard deviation {sigma} on {channels}, drawn per sample from the episode's "
        f"seed (`measurement_noise={sigma}`, `ptc_env.sensors`); physics, reward and metrics use the true errors"
    )


def _action_text(cfg: Any) -> str:
    if cfg.input_hold == "u":
        law = (
            "v_i, turned into u_i = (−f_i + v_i) / g_i (eq. CLtransformation) at the sample and held over the "
            'period (`input_hold="u"`)'
        )
    else:
        law = "v_i, applied as u_i = (−f_i + v_i) / g_i (eq. CLtransformation)"
    return f"{law}; |v_i| ≤ {_num(cfg.action_bound)} (clipped, counted as `sat`)"


def _initial_text(cfg: Any) -> str:
    x0 = f"U({_num(cfg.initial_range[0])}, {_num(cfg.initial_range[1])}) per component, per episode"
    if not isinstance(cfg.initial_state, str):
        x0 = "fixed"
    elif cfg.initial_state == "paper":
        x0 = "the paper's Table 1"
    leader = "[-1, 0, …, 0]" if cfg.leader_state is None else _vec(cfg.leader_state)
    u_l = "u_l = 0" if cfg.leader_input is None else "a leader input u_l(t)"
    return f"x_i(0) ~ {x0}; leader x_l(0) = {leader}, {u_l}"


def _episode_table(task: Task, cfg: Any) -> str:
    rows = [
        ("scenario preset", f"`{cfg.scenario}`"),
        (
            "followers N, order n",
            f"{cfg.n_followers}, {cfg.order} (agents `follower_0` … `follower_{cfg.n_followers - 1}`)",
        ),
        ("graph", _graph_text(cfg)),
        ("agents", _agents_text(cfg)),
        (
            "prescribed time t_f, horizon",
            f"{_num(cfg.t_f)} s, {_num(cfg.horizon)} s ({int(round(cfg.horizon / cfg.dt))} control steps)",
        ),
        ("control period Δ", f"{_num(cfg.dt)} s, the action held over the period"),
        ("physics", _physics_text(cfg)),
        ("communication", _comm_text(cfg)),
        ("measurements", _sensing_text(cfg)),
        ("disturbance", _disturbance_text(cfg)),
        ("initial states", _initial_text(cfg)),
        ("action", _action_text(cfg)),
        ("divergence", f"|x| > {_num(cfg.divergence_bound)} or a non-finite value ends the episode for every agent"),
    ]
    return "| property | value |\n|---|---|\n" + "\n".join(f"| {k} | {_cell_text(v)} |" for k, v in rows)


def _cell_text(text: str) -> str:
    return text.replace("|", "\\|")


def _spaces_text(task: Task) -> str:
    env = task.parallel_env()
    agent = env.possible_agents[0]
    obs, act = env.observation_space(agent), env.action_space(agent)
    norm = task.parallel_env(normalize_actions=True).action_space(agent)
    layout = env.observation_layout.slices
    lines = [
        f"Every agent (`follower_0` … `{env.possible_agents[-1]}`) has the same spaces:",
        "",
        f"- **observation** `{obs}`: the default local fields, in this order:",
        "",
        "| field | entries | meaning |",
        "|---|---|---|",
    ]
    for field, sl in layout.items():
        idx = f"{sl.start}" if sl.stop - sl.start == 1 else f"{sl.start}–{sl.stop - 1}"
        lines.append(f"| `{field}` | {idx} | {_cell_text(_FIELD_MEANING.get(field, ''))} |")
    lines += [
        "",
        f"- **action** `{act}`: v_i, the auxiliary input; with `normalize_actions=True` (a policy's own choice) "
        f"`{norm}`, scaled to the bound.",
        "",
        "A policy may choose only its own view and a learner its training reward: "
        f"{', '.join(f'`{k}`' for k in FREE_KEYS)} "
        "(`task.make_config(**choices)`, `task.parallel_env(**choices)`); the opt-in observation fields are "
        "`leader_weight`, `disagreement` and `leader_relative_state` (the last is not local).",
    ]
    return "\n".join(lines)


def _reward_text(cfg: Any) -> str:
    r = cfg.reward
    return (
        "Local, per agent and control step k (`ptc_env.reward`), with e_i^f taken after the step:\n\n"
        "$$\n"
        r"r_i(k) = -\Delta\left(w_\text{pre}\,\|e_i^f\|^2\,[t < t_f] + w_\text{post}\,\|e_i^f\|\,[t \ge t_f]"
        r" + w_\text{effort}\,v_i(k)^2\right)"
        "\n$$\n\n"
        f"with w_pre = {_num(r.w_pre)}, w_post = {_num(r.w_post)}, w_effort = {_num(r.w_effort)}, and "
        f"−{_num(r.divergence_penalty)} for a step that diverges. The transient is free (w_pre = 0): the "
        "task asks for consensus at and after t_f. The benchmark's metrics do not use the reward, so a "
        "learner may train on another one (`reward` is a free key)."
    )


def _learned_sources(summary: dict[str, Any]) -> list[str]:
    """The training tasks of the learned rows of a shipped table, in order."""
    return list(dict.fromkeys(r["trained_on"] for r in summary["json"] if r["kind"] != "scripted"))


def _seeds_text(task: Task, summary: dict[str, Any]) -> str:
    family = task.name.rsplit("_v", 1)[0]
    trained = (
        " and ".join("this task" if s == task.name else f"[`{s}`]({s}.md)" for s in _learned_sources(summary)) or "none"
    )
    return "\n".join(
        [
            f"- **Evaluation episodes**: {task.episodes}, seeds {task.seed:,} … {task.seed + task.episodes - 1:,}: "
            f"episode k is `reset(seed={task.seed:,} + k)` (the same x(0), disturbance draws and dropouts for every "
            "policy). Training runs seed their environments from their own training seed, so they never see "
            "these episodes.",
            f"- **Validation episodes**: {task.validation_episodes}, seeds {task.validation_seed:,} … "
            f'{task.validation_seed + task.validation_episodes - 1:,} (`task.seeds(split="validation")`): for '
            "tuning and choosing (the scripted row a learned one is compared with), never for a reported number.",
            f"- **Tolerances**: ε ∈ {{{', '.join(_sci(e) for e in task.eps)}}} for success(ε) and "
            f"T_s(ε), relative to ‖e^f(0)‖; the headline one is {_sci(task.eps[0])}.",
            f"- **Learned rows**: models trained on {trained}.",
            f"- **Version**: {task.version} of the `{family}` family. The task is frozen: `task.make_config()` "
            "accepts only the free keys above and raises `ValueError` for anything else, so every number "
            f"reported for `{task.name}` refers to exactly this definition. A changed task is a new task with "
            f"the next version (`{family}_v{task.version + 1}`), registered with `ptc_env.tasks.register_task`.",
        ]
    )


# --------------------------------------------------------------------------------------------------------
# the pages


def _link_rows(rows: list[list[str]], protocols: dict[str, str], prefix: str) -> list[list[str]]:
    """Link the policy cell of scripted rows to its protocol page, of learned rows to the methods."""
    out = []
    for r in rows:
        policy = r[0]
        base = policy.partition(":")[0]
        if base in protocols:
            cell = f"[`{policy}`]({prefix}{protocols[base]})"
        else:
            cell = f"[`{policy}`]({prefix}benchmark.md#learned-methods)"
        out.append([cell, *r[1:]])
    return out


#: The columns of the compact results table: (shipped header, keep the interval).
COMPACT_COLUMNS: tuple[tuple[str, bool], ...] = (
    ("success(1e-2)", True),
    ("IQM ‖e^f(t_f)‖", True),
    ("IQM ∫v²", True),
    ("success(1e-4)", False),
    ("median T_s(1e-2)", False),
    ("IQM hold", False),
    ("IQM max|v|", False),
    ("trained on", False),
    ("vs", False),
    ("verdict", False),
)


def _results_tables(summary: dict[str, Any], protocols: dict[str, str], prefix: str) -> str:
    """The compact table (the headline columns, intervals where they matter, on one line each) and the
    shipped table with every column in a collapsed block."""
    header, align, rows = summary["header"], summary["align"], summary["rows"]
    linked = _link_rows(rows, protocols, prefix)
    runs = header.index("runs")
    cols = [(header.index(h), keep) for h, keep in COMPACT_COLUMNS if h in header]
    compact_rows = []
    for raw, link in zip(rows, linked):
        policy = link[0] + (f"\u00a0({raw[runs]}\u00a0runs)" if raw[runs] not in ("1", "") else "")
        cells = [raw[i] if keep else raw[i].split(" [")[0] for i, keep in cols]
        compact_rows.append([policy] + [c.replace(" ", "\u00a0") for c in cells])
    compact = _table([header[0]] + [header[i] for i, _ in cols], [align[0]] + [align[i] for i, _ in cols], compact_rows)
    full = _table(header, align, linked)
    return "\n".join(
        [
            compact,
            "",
            '??? note "Every column, as shipped in `summary.md`"',
            "",
            "\n".join("    " + line for line in full.splitlines()),
        ]
    )


def _figures(headline_dir: Path, name: str, summary: dict[str, Any]) -> list[tuple[str, Path]]:
    """``(destination under docs/tasks/figures, source)``: the task's figure and the learning curves of the
    methods trained on this task."""
    src = headline_dir / name / "figures"
    out = []
    if (src / f"{name}.png").is_file():
        out.append((f"{name}/{name}.png", src / f"{name}.png"))
    for r in summary["json"]:
        if r["kind"] != "scripted" and r.get("trained_on") == name and (src / f"learning_{r['policy']}.png").is_file():
            out.append((f"{name}/learning_{r['policy']}.png", src / f"learning_{r['policy']}.png"))
    return out


def figure_copies(headline_dir: str | Path = HEADLINE_DIR, docs_dir: str | Path = DOCS_DIR) -> dict[Path, Path]:
    """``{destination: source}`` of every figure the pages show."""
    hd, dd = Path(headline_dir), Path(docs_dir)
    return {
        dd / "tasks" / "figures" / dest: src
        for name in list_tasks()
        for dest, src in _figures(hd, name, _summary(hd, name))
    }


def task_page(name: str, headline_dir: str | Path = HEADLINE_DIR, docs_dir: str | Path = DOCS_DIR) -> str:
    """The Markdown of ``docs/tasks/<name>.md``."""
    hd, dd = Path(headline_dir), Path(docs_dir)
    task = get_task(name)
    cfg = task.make_config()
    summary = _summary(hd, name)
    if summary["task"] != _recorded(task):
        raise ValueError(f"{hd / name / 'summary.json'} records another definition of {name!r} than the code's")
    protocols = protocol_pages(dd)
    best = _best_scripted(summary)
    figures = _figures(hd, name, summary)
    parts = [
        f"# `{name}`",
        "",
        f"{task.description[0].upper()}{task.description[1:]}."
        + ("" if task.headline else f" Learned models: those of [`{task.train_task}`]({task.train_task}.md)."),
        "",
        '!!! note "Generated page"',
        f'    Written by `python -m baselines.harness.pages` from `ptc_env.get_task("{name}")` and the '
        f"shipped files under `{HEADLINE_DIR}/{name}/`; edit those, not this page.",
        "",
        "## What it tests",
        "",
        task_notes(name),
        "",
        "## Dynamics, graph and disturbance",
        "",
        _episode_table(task, cfg),
        "",
        "## Observation and action spaces",
        "",
        _spaces_text(task),
        "",
        "## Reward",
        "",
        _reward_text(cfg),
        "",
        "## Seeds and version",
        "",
        _seeds_text(task, summary),
        "",
        "## Results",
        "",
        f"From `{HEADLINE_DIR}/{name}/summary.md` (also `summary.csv`, `summary.json` and `episodes.csv`, one "
        "row per episode). Scripted rows link to their protocol's page; learned rows to the "
        "[learned methods](../benchmark.md#learned-methods). All tasks side by side: [Results](../results.md).",
        "",
        summary["caption"],
        "",
        _results_tables(summary, protocols, "../"),
        "",
        f"The best scripted row here (highest success(1e-2), then the smallest IQM ‖e^f(t_f)‖) is `{best['spec']}`.",
        "",
    ]
    parts += (
        _figures_text(name, figures) + _animation_text(task, best["spec"], dd) + _reproduce_text(task, best["spec"])
    )
    return "\n".join(parts)


def _figures_text(name: str, figures: list[tuple[str, Path]]) -> list[str]:
    """A task page's figure and the learning curves of the methods trained on it."""
    parts: list[str] = []
    for dest, _src in figures:
        if dest.endswith(f"/{name}.png"):
            parts += [
                f"![{name}: {FIGURE_ALT}](figures/{dest})",
                "",
            ]
    learning = [dest for dest, _ in figures if "/learning_" in dest]
    if learning:
        parts += [
            "Learning curves of the methods trained on this task (return, success and T_s against environment "
            "steps, one line per training seed):",
            "",
        ]
        for dest in learning:
            method = dest.rsplit("/learning_", 1)[1][: -len(".png")]
            parts += [f"![learning curves of {method}](figures/{dest})", ""]
    return parts


def _animation_text(task: Task, spec: str, dd: Path) -> list[str]:
    """A task page's animation, or the command that makes it."""
    name = task.name
    parts: list[str] = []
    parts += ["## Animation", ""]
    gif = dd / "tasks" / "animations" / f"{name}.gif"
    if gif.is_file():
        parts += [
            f"One episode (seed {task.seed:,}, the first evaluation episode) under `{spec}`:",
            "",
            f"![{name}: one episode under {spec}](animations/{name}.gif)",
            "",
        ]
    else:
        parts += [
            f"Not generated yet: `python -m baselines.harness.pages --animations` simulates the first evaluation "
            f"episode (seed {task.seed:,}) under `{spec}` into `docs/tasks/animations/{name}.gif`.",
            "",
        ]
    return parts


def _reproduce_text(task: Task, spec: str) -> list[str]:
    """A task page's commands and its recorded definition."""
    name = task.name
    parts: list[str] = []
    parts += [
        "## Reproduce",
        "",
        "```bash",
        "# every TBG protocol and local comparator on the task's episodes",
        f"ptc-env evaluate --task {name} --out results/{name}",
        "# one policy (a spec with gains works too)",
        f"ptc-env evaluate --task {name} --policy {spec} --out results/{name}_best",
        "# this table, with the shipped learned models (and this page)",
        f"ptc-env benchmark --tasks {name} --out {HEADLINE_DIR} --overwrite",
        "```",
        "",
        "## Definition",
        "",
        "`task.as_dict()`, as every result file records it:",
        "",
        "```json",
        json.dumps(_recorded(task), indent=2, ensure_ascii=False),
        "```",
        "",
    ]
    return parts


def _best_strings(summary: dict[str, Any], row: dict[str, Any]) -> tuple[str, str]:
    """The success(1e-2) and IQM ||e^f(t_f)|| cells of ``row`` as the shipped table prints them."""
    header = summary["header"]
    cells = summary["rows"][summary["json"].index(row)]
    return cells[header.index("success(1e-2)")], cells[header.index("IQM ‖e^f(t_f)‖")]


def tasks_index_page(headline_dir: str | Path = HEADLINE_DIR, docs_dir: str | Path = DOCS_DIR) -> str:
    """The Markdown of ``docs/tasks/index.md``."""
    hd = Path(headline_dir)
    summaries = {name: _summary(hd, name) for name in list_tasks()}
    trained_here = [n for n in list_tasks() if n in _learned_sources(summaries[n])]
    lines = [
        "# Benchmark tasks",
        "",
        '!!! note "Generated page"',
        "    Written by `python -m baselines.harness.pages` from `ptc_env.list_tasks()` and the shipped files "
        f"under `{HEADLINE_DIR}/`.",
        "",
        "A benchmark number refers to a frozen, versioned task (`ptc-env tasks`, `ptc_env.list_tasks()`, "
        "`ptc_env.get_task(name)`): an env configuration plus its evaluation protocol (episodes, seeds, "
        "tolerances). Its physics cannot be overridden (`task.make_config(dt=...)` raises); a policy "
        "chooses only its own view (observation fields, dtype, action normalization) and a learner its "
        "reward. A changed task is a new version. Learned methods are trained on "
        + ", ".join(f"`{n}`" for n in trained_here)
        + "; every other task evaluates their models unchanged.",
        "",
        "| task | what | learned models from | best scripted row: success(1e-2), IQM ‖e^f(t_f)‖ |",
        "|---|---|---|---|",
    ]
    for name in list_tasks():
        task = get_task(name)
        summary = summaries[name]
        best = _best_scripted(summary)
        success, err = _best_strings(summary, best)
        trained = ", ".join("this task" if t == name else f"`{t}`" for t in _learned_sources(summary)) or "none"
        lines.append(
            f"| [`{name}`]({name}.md) | {_cell_text(task.description)} | {trained} | "
            f"`{best['spec']}`: {success.split(' [')[0]}, {err.split(' [')[0]} |"
        )
    lines += [
        "",
        "Each page gives the task's dynamics, graph and disturbance, its observation and action spaces "
        "(read from an env made from the task), its reward, seeds and version, its results table and "
        "figure, and an animation of one episode. How the table is made: "
        "[Benchmark methodology](../benchmark.md); all tables on one page: [Results](../results.md).",
        "",
        "```bash",
        "ptc-env tasks                                                 # the list, with descriptions",
        "ptc-env evaluate --task consensus_disturbed_v0 --out results/bench",
        "```",
        "",
    ]
    return "\n".join(lines)


def results_page(headline_dir: str | Path = HEADLINE_DIR, docs_dir: str | Path = DOCS_DIR) -> str:
    """The Markdown of ``docs/results.md``: every task's shipped table and figure."""
    hd, dd = Path(headline_dir), Path(docs_dir)
    protocols = protocol_pages(dd)
    parts = [
        "# Results: the headline benchmark",
        "",
        '!!! note "Generated page"',
        "    Written by `python -m baselines.harness.pages` from the shipped files under "
        f"`{HEADLINE_DIR}/` (`headline.md` has the same tables); edit those, not this page.",
        "",
        "Every TBG protocol, every comparator that runs on local information and the learned methods, on "
        "each frozen task's evaluation episodes, produced by `ptc-env benchmark --out "
        f"{HEADLINE_DIR} --overwrite` (it evaluates the shipped runs under `benchmarks/results/runs/`; `--train` "
        "retrains them). How the rows, metrics and intervals are made, and what the numbers say: "
        "[Benchmark methodology](benchmark.md). Each task's definition: [Benchmark tasks](tasks/index.md).",
        "",
    ]
    for name in list_tasks():
        task = get_task(name)
        summary = _summary(hd, name)
        trained = "" if task.headline else f" Learned models: those of `{task.train_task}`."
        parts += [
            f"## {name}",
            "",
            f"[Task page](tasks/{name}.md): {task.description}.{trained}",
            "",
            _results_tables(summary, protocols, ""),
            "",
        ]
        for dest, _src in _figures(hd, name, summary):
            if dest.endswith(f"/{name}.png"):
                parts += [
                    f"![{name}: {FIGURE_ALT}](tasks/figures/{dest})",
                    "",
                ]
    parts += [
        "## Table columns",
        "",
        "The caption every table shares (task-specific values on each task page):",
        "",
        _columns_caption(_summary(hd, list_tasks()[0])["caption"]),
        "",
    ]
    return "\n".join(parts)


def _columns_caption(caption: str) -> str:
    """The part of a summary caption that defines the metrics and columns (the same for every task)."""
    i = caption.find("success(eps):")
    return caption[i:] if i >= 0 else caption


def pages(headline_dir: str | Path = HEADLINE_DIR, docs_dir: str | Path = DOCS_DIR) -> dict[Path, str]:
    """Every generated page, ``{path under docs_dir: Markdown}``, built in memory."""
    dd = Path(docs_dir)
    out = {dd / "tasks" / "index.md": tasks_index_page(headline_dir, docs_dir)}
    for name in list_tasks():
        out[dd / "tasks" / f"{name}.md"] = task_page(name, headline_dir, docs_dir)
    out[dd / "results.md"] = results_page(headline_dir, docs_dir)
    return out


def readme_results(headline_dir: str | Path = HEADLINE_DIR) -> str:
    """The README's results block: one row per task learning is trained on, its strongest scripted row (the
    one the learned rows are compared with, chosen on the validation split) against its best learned row
    (the best verdict, then the smallest paired difference), with that row's paired verdict; cells as the
    shipped table prints them, every other row and task linked."""
    hd = Path(headline_dir)
    lines = [
        "Each task learning is trained on, on its 100 frozen test episodes (`ptc-env benchmark`, "
        f"outputs under `{HEADLINE_DIR}/`): the strongest scripted row, chosen on the validation episodes, against "
        "the best learned method (three training seeds), 95 % intervals in brackets. Δ‖e^f(t_f)‖/tol is the "
        "paired difference of the final error in units of the task's tolerance (negative: learning is better); "
        f"the verdict follows one rule: wins if the paired Δ‖e^f(t_f)‖ interval lies below −{MARGIN:.0%} of the "
        f"tolerance at no more than {EFFORT_RATIO:g}× the scripted ∫v², loses if it lies above +{MARGIN:.0%} or the "
        f"effort is above {EFFORT_RATIO:g}×, ties otherwise ([methodology](docs/benchmark.md)). Every row, the "
        "other tasks and the figures: "
        "[docs/results.md](docs/results.md).",
        "",
    ]
    header = ("task", "strongest scripted", "success(1e-2)", "IQM ‖e^f(t_f)‖", "best learned", "success(1e-2)",
              "IQM ‖e^f(t_f)‖", "Δ‖e^f(t_f)‖/tol", "verdict")  # fmt: skip
    names = [name for name in list_tasks() if get_task(name).headline]
    table = [_verdict_row(name, _summary(hd, name)) for name in names]
    lines.append(markdown_table(header, table, left=2))
    lines += ["", _verdict_sentence(names, table)]
    return "\n".join(lines)


def _verdict_sentence(names: list[str], table: list[list[str]]) -> str:
    """The verdict column in words: the tasks (``names``, one per row of ``table``) where the best learned
    method wins, ties and loses."""
    groups: dict[str, list[str]] = {"wins": [], "ties": [], "loses": []}
    for name, row in zip(names, table, strict=True):
        if row[-1] in groups:
            task = f"`{name}`"
            groups[row[-1]].append(f"{task} ({row[4]}, Δ/tol {row[-2]})" if row[-1] == "wins" else task)
    words = {k: ", ".join(v) if v else "none" for k, v in groups.items()}
    return (
        f"By that rule the best learned method wins on {words['wins']}; ties on {words['ties']}; "
        f"and loses on {words['loses']}."
    )


_RANK = {"wins": 0, "ties": 1, "loses": 2}


def _verdict_row(name: str, summary: dict[str, Any]) -> list[str]:
    """One task's README row: its strongest scripted row against its best learned one (see readme_results)."""
    rows, cells, head = summary["json"], summary["rows"], summary["header"]
    learned = [i for i, r in enumerate(rows) if r["kind"] == "learned" and r.get("verdict")]
    task_cell = f"[`{name}`](docs/tasks/{name}.md)"
    if not learned:
        best = _best_scripted(summary)
        i = next(k for k, r in enumerate(rows) if r["policy"] == best["policy"])
        return [task_cell, f"`{rows[i]['policy']}`", *_cells(cells[i], head), "—", "—", "—", "—", "no learned rows"]
    delta = head.index("Δe_tf/tol")
    b = min(learned, key=lambda i: (_RANK[rows[i]["verdict"]], _number(cells[i][delta]), i))
    s = next(k for k, r in enumerate(rows) if r["policy"] == rows[b]["vs"])
    return [task_cell, f"`{rows[s]['policy']}`", *_cells(cells[s], head), f"`{rows[b]['policy']}`",
            *_cells(cells[b], head), cells[b][delta], rows[b]["verdict"]]  # fmt: skip


def _cells(row: list[str], head: list[str]) -> list[str]:
    return [row[head.index("success(1e-2)")], row[head.index("IQM ‖e^f(t_f)‖")]]


def _number(cell: str) -> float:
    try:
        return float(cell)
    except ValueError:
        return math.inf


def _readme_text(readme: str | Path, headline_dir: str | Path) -> str | None:
    """``readme``'s text with its results block regenerated; None if it has no block (no markers)."""
    text = Path(readme).read_text(encoding="utf-8")
    if README_BEGIN not in text or README_END not in text:
        return None
    head, rest = text.split(README_BEGIN, 1)
    tail = rest.split(README_END, 1)[1]
    return f"{head}{README_BEGIN}\n{readme_results(headline_dir)}\n{README_END}{tail}"


def stale_pages(
    headline_dir: str | Path = HEADLINE_DIR, docs_dir: str | Path = DOCS_DIR, readme: str | Path | None = None
) -> list[Path]:
    """The generated pages and copied figures under ``docs_dir`` (and ``readme``, if it has a results block)
    that are missing or differ from what :func:`write_pages` would write now."""
    stale = [p for p, text in pages(headline_dir, docs_dir).items() if not p.is_file() or p.read_text() != text]
    if readme is not None and Path(readme).is_file():
        text = _readme_text(readme, headline_dir)
        if text is not None and text != Path(readme).read_text(encoding="utf-8"):
            stale.append(Path(readme))
    stale += [
        d
        for d, s in figure_copies(headline_dir, docs_dir).items()
        if not d.is_file() or d.read_bytes() != s.read_bytes()
    ]
    return stale


def write_pages(
    headline_dir: str | Path = HEADLINE_DIR,
    docs_dir: str | Path = DOCS_DIR,
    animations: bool = False,
    readme: str | Path | None = None,
) -> list[Path]:
    """Write the task pages, ``docs/results.md`` and the figures they show (with ``animations``, first the
    GIFs of :func:`write_animations`; with ``readme``, the results block between :data:`README_BEGIN` and
    :data:`README_END` of that file, if it has one); returns the files written."""
    written: list[Path] = []
    if readme is not None and Path(readme).is_file():
        text = _readme_text(readme, headline_dir)
        if text is not None:
            Path(readme).write_text(text, encoding="utf-8")
            written.append(Path(readme))
    if animations:
        written += write_animations(headline_dir, docs_dir)
    for dest, src in figure_copies(headline_dir, docs_dir).items():
        dest.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(src, dest)
        written.append(dest)
    for path, text in pages(headline_dir, docs_dir).items():
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
        written.append(path)
    return written


def write_animations(
    headline_dir: str | Path = HEADLINE_DIR,
    docs_dir: str | Path = DOCS_DIR,
    tasks: Sequence[str] | None = None,
    fps: int | None = None,
    max_frames: int | None = None,
) -> list[Path]:
    """Simulate each task's first evaluation episode under :func:`animation_policy` and write
    ``docs/tasks/animations/<task>.gif`` with :func:`ptc_env.render.animate`; with every task (``tasks`` None)
    also the front page's episode, :data:`EPISODE_GIF`."""
    import ptc_env
    from ptc_env.render import animate

    from ..registry import fields_for, make_policy, parse_policy_spec

    folder = Path(docs_dir) / "tasks" / "animations"
    folder.mkdir(parents=True, exist_ok=True)
    jobs = [(name, animation_policy(name, headline_dir), folder / f"{name}.gif") for name in tasks or list_tasks()]
    if tasks is None:
        jobs.append((EPISODE_GIF[0], EPISODE_GIF[1], Path(docs_dir) / EPISODE_GIF[2]))
    written = []
    for name, spec, path in jobs:
        task = get_task(name)
        policy_name, gains = parse_policy_spec(spec) or (spec, {})
        env = task.parallel_env(observation_fields=fields_for([policy_name]))
        policy = make_policy(policy_name, env, **gains)
        traj = ptc_env.rollout(env, policy, seed=task.seed)
        path.parent.mkdir(parents=True, exist_ok=True)
        animate(traj, path, fps=fps, max_frames=max_frames, title=f"{name}: {spec}, seed {task.seed:,}")
        written.append(path)
    return written


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m baselines.harness.pages",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ap.add_argument(
        "--headline", default=HEADLINE_DIR, help=f"the headline benchmark's folder (default {HEADLINE_DIR})"
    )
    ap.add_argument("--docs", default=DOCS_DIR, help=f"the documentation folder (default {DOCS_DIR})")
    ap.add_argument("--readme", default="README.md", help="the README whose results block to rewrite, if it has one")
    ap.add_argument("--animations", action="store_true", help="also simulate one episode per task into a GIF")
    ap.add_argument("--tasks", nargs="+", help="with --animations: only these tasks' GIFs")
    ap.add_argument("--check", action="store_true", help="write nothing; exit 1 if a page or figure is stale")
    args = ap.parse_args(argv)
    if args.check:
        stale = stale_pages(args.headline, args.docs, args.readme)
        for p in stale:
            print(f"stale: {p}")
        print("up to date" if not stale else f"{len(stale)} stale; run python -m baselines.harness.pages")
        return 1 if stale else 0
    written: list[Path] = []
    if args.animations:
        written += write_animations(args.headline, args.docs, tasks=args.tasks)
    written += write_pages(args.headline, args.docs, readme=args.readme)
    docs = Path(args.docs)
    print(
        f"wrote {len(written)} files under {docs}: {docs / 'tasks'}/*.md, {docs / 'results.md'}, "
        f"{docs / 'tasks' / 'figures'}/" + (f", {docs / 'tasks' / 'animations'}/*.gif" if args.animations else "")
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
