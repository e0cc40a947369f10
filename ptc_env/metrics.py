"""Episode metrics: the benchmark's definitions of error, settling, effort and return.

Every metric used by the benchmark (CLI tables, figures, result files) is defined here,
once, as a pure function of a :class:`~ptc_env.trajectory.Trajectory`.  Notation:

* ``t_k``, ``k = 0..T``: the sample times ``traj.t``;
* ``e_i(t_k)``: the consensus error e_i^f of follower ``i`` (eq. ``follower_error`` of the
  paper), ``traj.e[k, i]``, a vector of the agent order ``n``;
* ``v_{k,i}``: the auxiliary input of follower ``i`` applied (zero-order hold) on
  ``[t_k, t_{k+1})``, ``traj.v[k, i]``, ``k = 0..T-1``;
* ``h_k = t_{k+1} - t_k``: the length of step ``k`` (equal to ``traj.dt`` on the uniform
  control grid).

Functions taking ``per_agent`` return a float for the whole system by default and an array
of shape ``(N,)`` (one entry per follower, in ``traj.agents`` order) when ``per_agent=True``. The input
metrics take ``signal="v"`` (the auxiliary input, the action) or ``signal="u"`` (the physical input
u = (v - f)/g, eq. CLtransformation, recorded at the start of each step).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable, Mapping, Sequence

import numpy as np

from ptc_env.graphs import disagreement as graph_disagreement
from ptc_env.time_grid import TIME_RTOL, time_threshold
from ptc_env.trajectory import BLOCK_ENTRIES, Trajectory

__all__ = [
    "TIME_RTOL",
    "SUMMARY_KEYS",
    "error_norms",
    "overall_error_norm",
    "index_at",
    "error_at",
    "settling_time",
    "relative_settling_time",
    "settling_of_norms",
    "success",
    "success_of_norms",
    "hold_error",
    "BENCHMARK_EPS",
    "eps_name",
    "max_abs_input",
    "input_energy",
    "input_l1",
    "total_variation",
    "saturation",
    "episode_return",
    "consensus_reached",
    "disagreement",
    "as_agreement",
    "summarize",
    "per_agent_table",
    "markdown_table",
    "format_table",
]


Metric = float | np.ndarray


# --------------------------------------------------------------------------- errors


def error_norms(traj: Trajectory) -> np.ndarray:
    """Per-agent consensus error norms ``||e_i^f(t_k)||_2``.

    Returns:
        Array of shape ``(T+1, N)``; entry ``[k, i]`` is the Euclidean norm of the
        ``n``-vector ``e_i^f(t_k)``.  Non-finite errors give non-finite norms.
    """
    e = np.asarray(traj.e, dtype=float)
    return np.sqrt(np.sum(e * e, axis=-1))


def overall_error_norm(traj: Trajectory) -> np.ndarray:
    """Norm of the stacked error ``||e^f(t_k)|| = sqrt(sum_i ||e_i^f(t_k)||_2^2)``.

    This is the paper's ``||e^f(t)||`` with ``e^f = [e_1^fT, ..., e_N^fT]^T``.

    Returns:
        Array of shape ``(T+1,)``.
    """
    e = np.asarray(traj.e, dtype=float)
    out = np.empty(e.shape[:-2])
    rows = max(1, BLOCK_ENTRIES // max(1, e.shape[-2] * e.shape[-1]))
    for k in range(0, e.shape[0], rows):  # blocks of samples (trajectory.BLOCK_ENTRIES)
        block = e[k : k + rows]
        out[k : k + rows] = np.sum(block * block, axis=(-2, -1))
    return np.sqrt(out)


def _overall(traj: Trajectory, norms: np.ndarray | None) -> np.ndarray:
    """``norms`` if the caller has the record's :func:`overall_error_norm` (every verdict of :func:`summarize`
    reads it, and it is the costly part of each), else computed."""
    return overall_error_norm(traj) if norms is None else norms


def index_at(traj: Trajectory, time: float) -> int:
    """Index of the sample that represents ``time`` on the record's grid.

    Defined as the smallest ``k`` with ``t_k >= time - TIME_RTOL * max(1, |time|)``; the
    slack makes the look-up robust to grids built by accumulating ``dt`` (e.g. ``t_f = 5``
    is found at the sample ``4.999999999999`` rather than the next one).

    Raises:
        ValueError: if ``time`` lies beyond the last sample of the record.
    """
    return _index_of(np.asarray(traj.t, dtype=float), time)


def _index_of(t: np.ndarray, time: float) -> int:
    """:func:`index_at` on the sample times ``t`` themselves."""
    time = float(time)
    threshold = time_threshold(time)
    k = int(np.searchsorted(t, threshold, side="left"))
    if k >= t.shape[0]:
        last = float(t[-1]) if t.shape[0] else float("nan")
        raise ValueError(f"time={time!r} is beyond the last sample of the record (t[-1]={last!r})")
    return k


def error_at(traj: Trajectory, time: float | None = None) -> tuple[np.ndarray, float]:
    """Consensus error norms at ``time`` (default: the prescribed time ``t_f``).

    Returns:
        ``(per_agent, overall)``: ``per_agent[i] = ||e_i^f(t_k)||_2`` and
        ``overall = ||e^f(t_k)||`` at ``k = index_at(traj, time)``.

    Raises:
        ValueError: if ``time`` is beyond the record (see :func:`index_at`).
    """
    k = index_at(traj, traj.t_f if time is None else time)
    return error_norms(traj)[k].copy(), float(overall_error_norm(traj)[k])


def _settling_from_below(t: np.ndarray, below: np.ndarray) -> np.ndarray:
    """Settling time along axis 0 of the boolean ``below`` (``norm < tol``), ``(T+1, ...)``."""
    # stays[k] is True iff below[j] for all j >= k (reverse cumulative AND).
    stays = np.flip(np.logical_and.accumulate(np.flip(below, axis=0), axis=0), axis=0)
    any_stays = stays.any(axis=0)
    first = np.argmax(stays, axis=0)  # first True, 0 when none (masked below)
    return np.where(any_stays, t[first], np.inf)


def settling_time(traj: Trajectory, tol: float, *, per_agent: bool = False, norms: np.ndarray | None = None) -> Metric:
    """Settling time to the tolerance ``tol``.

    The settling time is the first sample time ``t_k`` such that the error norm is strictly
    below ``tol`` at ``t_k`` and at every later sample of the record; ``np.inf`` when there
    is no such sample (in particular when the last sample is not below ``tol``, or any
    later norm is non-finite) and whenever the trajectory diverged.  The overall version
    uses :func:`overall_error_norm`, the per-agent version :func:`error_norms`.

    Only the samples are inspected: a sampled error that dips below ``tol`` and rises again
    settles at the later crossing.
    """
    t = np.asarray(traj.t, dtype=float)
    if per_agent:
        n_agents = np.asarray(traj.e).shape[1]
        if traj.diverged:
            return np.full(n_agents, np.inf)
        return _settling_from_below(t, error_norms(traj) < tol).astype(float)
    if traj.diverged:
        return math.inf
    return float(_settling_from_below(t, _overall(traj, norms) < tol))


#: The relative tolerances epsilon of the benchmark's settling time T_s(eps) and success(eps).
BENCHMARK_EPS: tuple[float, ...] = (1e-2, 1e-4)


def eps_name(eps: float) -> str:
    """The tolerance as it appears in a column name: ``1e-2`` for 0.01, ``5e-3`` for 0.005."""
    mant, _, exp = f"{float(eps):.0e}".partition("e")
    return f"{mant}e{int(exp)}"


def relative_settling_time(traj: Trajectory, eps: float, *, norms: np.ndarray | None = None) -> float:
    """The benchmark's settling time T_s(eps): the first sample time t_k such that
    ``||e^f(t_j)|| <= eps ||e^f(0)||`` at every sample j >= k up to the end of the record (the horizon).

    Relative to the initial error so that one eps means the same on every graph size and x(0); ``np.inf``
    when the last sample is above the threshold, some later norm is non-finite, or the episode diverged.
    """
    if traj.diverged:
        return math.inf
    return float(settling_of_norms(np.asarray(traj.t, dtype=float), _overall(traj, norms), eps))


def settling_of_norms(t: np.ndarray, norms: np.ndarray, eps: float) -> np.ndarray:
    """T_s(eps) of error-norm records ``norms`` ``(T+1, ...)`` sampled at ``t`` ``(T+1,)``, along axis 0 (the
    definition of :func:`relative_settling_time`, for callers that keep only the norms)."""
    norms = np.asarray(norms, dtype=float)
    return _settling_from_below(np.asarray(t, dtype=float), norms <= eps * norms[:1])


def success(traj: Trajectory, eps: float, *, norms: np.ndarray | None = None) -> bool:
    """success(eps): T_s(eps) <= the first sample at or after t_f (:func:`index_at`), i.e. the error is within
    ``eps ||e^f(0)||`` at the prescribed time and stays there to the horizon. False if t_f is beyond the record."""
    return bool(success_of_norms(traj.t, _overall(traj, norms), eps, traj.t_f, diverged=traj.diverged))


def success_of_norms(
    t: np.ndarray, norms: np.ndarray, eps: float, t_f: float, diverged: bool | np.ndarray = False
) -> np.ndarray:
    """success(eps) of error-norm records ``norms`` ``(T+1, ...)`` sampled at ``t`` ``(T+1,)``, along axis 0
    (the definition of :func:`success`, for callers that keep only the norms): T_s(eps) (inf where
    ``diverged``) at or before the sample of ``t_f``; False everywhere if t_f is beyond the record."""
    t = np.asarray(t, dtype=float)
    norms = np.asarray(norms, dtype=float)
    try:
        k = _index_of(t, t_f)
    except ValueError:
        return np.zeros(norms.shape[1:], dtype=bool)
    t_s = np.where(diverged, math.inf, settling_of_norms(t, norms, eps))
    return t_s <= t[k]


def hold_error(traj: Trajectory, *, norms: np.ndarray | None = None) -> float:
    """The hold error ``max ||e^f(t_k)||`` over the samples from t_f (:func:`index_at`) to the horizon: how
    well consensus is kept after it is due. ``inf`` if the episode diverged, nan if t_f is beyond the record."""
    if traj.diverged:
        return math.inf
    try:
        k = index_at(traj, traj.t_f)
    except ValueError:
        return math.nan
    return float(np.max(_overall(traj, norms)[k:]))


# --------------------------------------------------------------------------- inputs


def _inputs_and_steps(traj: Trajectory, signal: str = "v") -> tuple[np.ndarray, np.ndarray]:
    """The input ``signal`` (``"v"``, the auxiliary input, or ``"u"``, the physical one; a record without
    ``u`` has u = v) as ``(T, N)`` floats and the step lengths ``h_k`` as ``(T, 1)``."""
    if signal not in ("v", "u"):
        raise ValueError(f"signal must be 'v' or 'u'; got {signal!r}")
    v = np.asarray(traj.u if signal == "u" and traj.u is not None else traj.v, dtype=float)
    t = np.asarray(traj.t, dtype=float)
    if v.shape[0] != t.shape[0] - 1:
        raise ValueError(f"inconsistent trajectory: v has {v.shape[0]} steps but t has {t.shape[0]} samples")
    return v, np.diff(t)[:, None]


def max_abs_input(traj: Trajectory, per_agent: bool = False, signal: str = "v") -> Metric:
    """Peak auxiliary input ``max_k |v_{k,i}|`` (overall: also max over agents), the paper's
    ``max(|v|)``.  An empty record gives 0."""
    v, _ = _inputs_and_steps(traj, signal)
    a = np.abs(v)
    if per_agent:
        return a.max(axis=0, initial=0.0)
    return float(a.max(initial=0.0))


def input_energy(traj: Trajectory, per_agent: bool = False, signal: str = "v") -> Metric:
    """Input energy ``int_0^{t_T} v_i(t)^2 dt = sum_k v_{k,i}^2 h_k`` (exact under the
    zero-order hold; ``h_k = dt`` on the control grid).  Overall: sum over agents."""
    v, h = _inputs_and_steps(traj, signal)
    per = np.sum(v * v * h, axis=0)
    return per if per_agent else float(per.sum())


def input_l1(traj: Trajectory, per_agent: bool = False, signal: str = "v") -> Metric:
    """Input L1 effort ``int_0^{t_T} |v_i(t)| dt = sum_k |v_{k,i}| h_k`` (zero-order hold).
    Overall: sum over agents."""
    v, h = _inputs_and_steps(traj, signal)
    per = np.sum(np.abs(v) * h, axis=0)
    return per if per_agent else float(per.sum())


def total_variation(traj: Trajectory, per_agent: bool = False, signal: str = "v") -> Metric:
    """Total variation (chattering) ``sum_{k=0}^{T-2} |v_{k+1,i} - v_{k,i}|`` of the applied
    input sequence; 0 with fewer than two steps.  Overall: sum over agents."""
    v, _ = _inputs_and_steps(traj, signal)
    per = np.sum(np.abs(np.diff(v, axis=0)), axis=0)
    return per if per_agent else float(per.sum())


def saturation(traj: Trajectory, bound: float) -> float:
    """The fraction of (step, agent) inputs v at the actuator bound ``|v| >= bound`` (to 1e-12 relative:
    where the core clipped); 0 without a finite bound or without steps."""
    if not math.isfinite(bound) or traj.v.size == 0:
        return 0.0
    return float(np.mean(np.abs(traj.v) >= bound * (1 - 1e-12)))


# --------------------------------------------------------------------------- rewards


def episode_return(traj: Trajectory, per_agent: bool = False) -> Metric:
    """Undiscounted return ``sum_k r_{k,i}``; overall: also summed over agents."""
    r = np.asarray(traj.rewards, dtype=float)
    per = r.sum(axis=0)
    return per if per_agent else float(per.sum())


# --------------------------------------------------------------------------- verdicts


def disagreement(traj: Trajectory, adjacency: np.ndarray) -> np.ndarray:
    """The leaderless error d_i(t_k) = sum_j a_ij (x_j - x_i), shape ``(T+1, N, n)`` (leader edge excluded).

    What a leaderless protocol (agreement on some x*, not on the leader) drives to zero; ``adjacency``
    is the graph's a_ij, dense or sparse.
    """
    x = np.asarray(traj.x, dtype=float)
    return graph_disagreement(adjacency, x.transpose(1, 0, 2)).transpose(1, 0, 2)


def as_agreement(traj: Trajectory, adjacency: np.ndarray) -> Trajectory:
    """``traj`` with ``e`` replaced by :func:`disagreement`: judge a leaderless protocol on its own objective."""
    return dataclasses.replace(traj, e=disagreement(traj, adjacency))


def consensus_reached(traj: Trajectory, tol: float = 1e-4, *, norms: np.ndarray | None = None) -> bool:
    """Whether prescribed-time consensus was reached to ``tol``.

    True iff the trajectory did not diverge, ``t_f`` lies within the record, and the overall
    error ``||e^f(t_k)||`` is strictly below ``tol`` at the sample of ``t_f``
    (:func:`index_at`) and at every later sample of the record.  The paper's criterion is
    ``||e^f(t_f)|| < 1e-4``.
    """
    if traj.diverged:
        return False
    try:
        k = index_at(traj, traj.t_f)
    except ValueError:
        return False
    return bool(np.all(_overall(traj, norms)[k:] < tol))


SUMMARY_KEYS: tuple[str, ...] = (
    "e_tf",
    "e0",
    *(f"T_s_{eps_name(e)}" for e in BENCHMARK_EPS),
    *(f"success_{eps_name(e)}" for e in BENCHMARK_EPS),
    "hold_error",
    "settling_time",
    "max_abs_v",
    "int_v2",
    "int_abs_v",
    "total_variation",
    "max_abs_u",
    "int_u2",
    "total_variation_u",
    "return",
    "consensus_at_tf",
    "diverged",
)


def summarize(traj: Trajectory, tol: float = 1e-4) -> dict[str, float]:
    """System-level metrics of one episode, in the order of :data:`SUMMARY_KEYS`:

    ``e_tf``: ``||e^f(t_f)||`` at the first sample >= t_f (nan if t_f is beyond the record);
    ``e0``: ``||e^f(0)||``;
    ``T_s_<eps>``: :func:`relative_settling_time` for each eps of :data:`BENCHMARK_EPS` (``T_s_1e-2``, ...);
    ``success_<eps>``: 1.0 if :func:`success` at that eps else 0.0;
    ``hold_error``: :func:`hold_error`;
    ``settling_time``: the absolute :func:`settling_time` to ``tol`` (the paper's test);
    ``max_abs_v``, ``int_v2``, ``int_abs_v``, ``total_variation``: :func:`max_abs_input`,
    :func:`input_energy`, :func:`input_l1`, :func:`total_variation` of v;
    ``max_abs_u``, ``int_u2``, ``total_variation_u``: the same for the physical input u;
    ``return``: :func:`episode_return`;
    ``consensus_at_tf``: 1.0 if :func:`consensus_reached` to ``tol`` (absolute) else 0.0;
    ``diverged``: 1.0 if the episode diverged else 0.0.
    """
    norms = overall_error_norm(traj)
    try:
        e_tf = norms[index_at(traj, traj.t_f)]  # error_at's overall value
    except ValueError:
        e_tf = math.nan
    out = {"e_tf": float(e_tf), "e0": float(norms[0])}
    for e in BENCHMARK_EPS:
        out[f"T_s_{eps_name(e)}"] = relative_settling_time(traj, e, norms=norms)
    for e in BENCHMARK_EPS:
        out[f"success_{eps_name(e)}"] = 1.0 if success(traj, e, norms=norms) else 0.0
    out.update(
        {
            "hold_error": hold_error(traj, norms=norms),
            "settling_time": float(settling_time(traj, tol, norms=norms)),
            "max_abs_v": float(max_abs_input(traj)),
            "int_v2": float(input_energy(traj)),
            "int_abs_v": float(input_l1(traj)),
            "total_variation": float(total_variation(traj)),
            "max_abs_u": float(max_abs_input(traj, signal="u")),
            "int_u2": float(input_energy(traj, signal="u")),
            "total_variation_u": float(total_variation(traj, signal="u")),
            "return": float(episode_return(traj)),
            "consensus_at_tf": 1.0 if consensus_reached(traj, tol, norms=norms) else 0.0,
            "diverged": 1.0 if traj.diverged else 0.0,
        }
    )
    return out


def per_agent_table(traj: Trajectory, tol: float = 1e-4) -> dict[str, np.ndarray]:
    """Per-follower versions of :func:`summarize`'s metrics, each an array of shape ``(N,)``.

    Keys: ``e_tf`` (``||e_i^f(t_f)||_2``, nan if ``t_f`` is beyond the record),
    ``settling_time``, ``max_abs_v``, ``int_v2``, ``int_abs_v``, ``total_variation``,
    ``return`` (all with ``per_agent=True``).
    """
    try:
        e_tf, _ = error_at(traj)
    except ValueError:
        e_tf = np.full(np.asarray(traj.e).shape[1], np.nan)
    return {
        "e_tf": np.asarray(e_tf, dtype=float),
        "settling_time": np.asarray(settling_time(traj, tol, per_agent=True), dtype=float),
        "max_abs_v": np.asarray(max_abs_input(traj, per_agent=True), dtype=float),
        "int_v2": np.asarray(input_energy(traj, per_agent=True), dtype=float),
        "int_abs_v": np.asarray(input_l1(traj, per_agent=True), dtype=float),
        "total_variation": np.asarray(total_variation(traj, per_agent=True), dtype=float),
        "return": np.asarray(episode_return(traj, per_agent=True), dtype=float),
    }


# --------------------------------------------------------------------------- output


def _cell(value: object, floatfmt: str) -> str:
    if value is None:
        return ""
    if isinstance(value, str):
        text = value
    elif isinstance(value, (bool, np.bool_)):
        text = "1" if value else "0"
    else:
        try:
            text = format(float(value), floatfmt)  # type: ignore[arg-type]
        except (TypeError, ValueError):
            text = str(value)
    return text


def markdown_table(header: Sequence[str], rows: Iterable[Sequence[str]], *, left: int = 1) -> str:
    """A Markdown table: the first ``left`` columns left-aligned, the others right-aligned (numbers), no
    trailing newline. Every table the project writes goes through here, because a ``|`` inside a cell
    (``max|v|``) ends the cell unless it is escaped as ``\\|``: each cell is escaped here, once.
    A row with another number of cells than the header raises ``ValueError``."""
    header = list(header)

    def line(cells: Sequence[str]) -> str:
        if len(cells) != len(header):
            raise ValueError(f"Markdown table: a row has {len(cells)} of the header's {len(header)} cells: {cells}")
        return "| " + " | ".join(str(c).replace("|", "\\|") for c in cells) + " |"

    align = ["---"] * min(left, len(header)) + ["---:"] * max(len(header) - left, 0)
    return "\n".join([line(header), "|" + "|".join(align) + "|"] + [line(list(r)) for r in rows])


def format_table(
    rows: Mapping[str, Mapping[str, float]],
    *,
    floatfmt: str = ".3g",
    index_name: str = "",
) -> str:
    """Markdown table of ``rows``: one row per name (e.g. a policy), in ``rows`` order.

    The columns are the union of the rows' keys, in first-seen (insertion) order; a row
    lacking a key gets an empty cell.  Numbers are written with ``format(x, floatfmt)``
    (``nan``/``inf`` as such), strings verbatim (``|`` escaped by :func:`markdown_table`).
    The header of the name column is ``index_name``.  No trailing newline.
    """
    columns: list[str] = []
    seen: set[str] = set()
    for metrics in rows.values():
        for key in metrics:
            if key not in seen:
                seen.add(key)
                columns.append(key)
    header = [_cell(index_name, floatfmt)] + [_cell(c, floatfmt) for c in columns]
    body = (
        [_cell(str(name), floatfmt)] + [_cell(metrics[c], floatfmt) if c in metrics else "" for c in columns]
        for name, metrics in rows.items()
    )
    return markdown_table(header, body)
