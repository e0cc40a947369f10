"""The batched simulator core: B copies of the leader-follower system stepped together.

:class:`BatchSim` advances the follower chains x_in' = f_i + g_i u_i + rho_i under the input transformation
u_i = (-f_i + v_i)/g_i (eq. CLtransformation), ``substeps`` physics steps (euler, rk4 or exact ZOH) per
control step, and reads out the consensus errors e^f = M_e S (eq. follower_error) and the neighbours'
inputs sum_j a_ij v_j(k - comm_delay) through a buffer, or, with ``comm_delay=0``, the loop of Remark 3
solved exactly, v = (L + M)^{-1} diag(beta) a; ``comm_dropout`` and ``comm_recovery`` lose messages on
the links. The substeps run compiled where the configuration allows (:mod:`ptc_env.kernel`), the numpy
loop being the reference. It knows nothing about PettingZoo or policies.

Public arrays put the batch axis first (``x``, ``e``: ``(B, N, n)``; ``v``, ``neighbour_input``:
``(B, N)``; ``x_leader``: ``(B, n)``) and are views of the internal buffers, whose batch axis is innermost
(``(N, n, B)``).

The model and its derivation: docs/simulator.md.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Literal, NamedTuple

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from . import kernel, validation
from .chain import zoh
from .disturbances import Disturbance, NoDisturbance
from .dynamics import AgentModels, FixedInitialState, Leader, UniformInitialState, default_leader, integrator_chain
from .graphs import Graph, disagreement, product
from .links import LinkChannel, link_matrix
from .validation import ACTION_MODES, INTEGRATORS

__all__ = ["BatchSim", "INTEGRATORS", "ACTION_MODES"]


InitialState = Callable[[np.random.Generator], np.ndarray]


class _Settings(NamedTuple):
    """:class:`BatchSim`'s scalar arguments, checked and normalized."""

    order: int
    substeps: int
    dt: float
    integrator: str
    action_mode: str
    comm_delay: int
    action_bound: float
    comm_dropout: float
    comm_recovery: float | None
    input_hold: str
    n_envs: int


def _checked_settings(**kw: object) -> _Settings:
    """The scalar arguments, each checked in this order (a ValueError names the first bad one), and together."""
    s = _Settings(
        order=validation.check_order(kw["order"]),
        substeps=validation.check_substeps(kw["substeps"]),
        dt=validation.check_real("dt", kw["dt"], 0.0, lo_open=True),
        integrator=validation.check_integrator(kw["integrator"]),
        action_mode=validation.check_action_mode(kw["action_mode"]),
        comm_delay=validation.check_comm_delay(kw["comm_delay"]),
        action_bound=validation.check_action_bound(kw["action_bound"]),
        comm_dropout=validation.check_comm_dropout(kw["comm_dropout"]),
        comm_recovery=validation.check_comm_recovery(kw["comm_recovery"]),
        input_hold=validation.check_input_hold(kw["input_hold"]),
        n_envs=validation.check_int("n_envs", kw["n_envs"], 1, validation.MAX_ENVS),
    )
    if s.comm_delay == 0 and s.action_mode != "v":
        raise ValueError("comm_delay=0 (the loop solved exactly) needs action_mode='v'")
    return s


class BatchSim:
    """``n_envs`` independent copies of one scenario, stepped in lockstep.

    Args:
        graph: communication graph (a_ij, b_i).
        order: n, the length of each integrator chain.
        dt: control period (an action is held for dt).
        substeps: physics steps per control step.
        integrator: ``"euler" | "rk4" | "exact"``.
        agents: nominal models used by the input transformation (default: integrator chains).
        plant: the true models (default: the nominal ones, i.e. no mismatch).
        disturbance: matched disturbance rho_i(t) (default none).
        leader: leader initial state and input (default x_l = [-1, 0, ...], u_l = 0).
        initial_state: ``(N, n)`` array, or a callable ``rng -> (N, n)`` sampled at each reset.
        comm_delay: control steps between an input being applied and its neighbours seeing it (>= 1),
            or 0 for instantaneous communication (the algebraic loop solved exactly).
        comm_dropout: probability p in [0, 1) that a link loses its message at a control step
            (docs/simulator.md); 0 disables the mechanism entirely.
        action_mode: ``"v"`` (auxiliary input, default) or ``"u"`` (raw plant input u_i).
        action_bound: actions are clipped to [-action_bound, action_bound]; ``inf`` disables.
        n_envs: B.
        backend: ``"auto"`` runs the substeps compiled where :func:`ptc_env.kernel.plan` supports the
            configuration and numba is installed, else in numpy; ``"numpy"`` always numpy (the reference).
        comm_recovery: None (losses independent over steps) or the probability in (0, 1] that a link that
            lost the last message delivers this one: persistent outages (:mod:`ptc_env.links`).
        input_hold: what the actuator holds over a control step with v actions: ``"v"`` (the transformation
            runs at the physics rate) or ``"u"`` (u computed from v at the sample, held; docs/simulator.md).
    """

    def __init__(  # long by design: each keyword is one physical or numerical property, mirroring EnvConfig
        self,
        *,
        graph: Graph,
        order: int,
        dt: float,
        substeps: int = 1,
        integrator: Literal["euler", "rk4", "exact"] = "euler",
        agents: AgentModels | None = None,
        plant: AgentModels | None = None,
        disturbance: Disturbance | None = None,
        leader: Leader | None = None,
        initial_state: np.ndarray | InitialState | None = None,
        comm_delay: int = 1,
        action_mode: Literal["v", "u"] = "v",
        action_bound: float = np.inf,
        n_envs: int = 1,
        comm_dropout: float = 0.0,
        backend: Literal["auto", "numpy", "numba"] = "auto",
        comm_recovery: float | None = None,
        input_hold: Literal["v", "u"] = "v",
    ) -> None:
        settings = _checked_settings(
            order=order, substeps=substeps, dt=dt, integrator=integrator, action_mode=action_mode,
            comm_delay=comm_delay, action_bound=action_bound, comm_dropout=comm_dropout,
            comm_recovery=comm_recovery, input_hold=input_hold, n_envs=n_envs,
        )  # fmt: skip
        self._set_system(graph, settings, agents, plant, disturbance, leader, initial_state)
        self._plan_physics(backend)
        self._build_coupling()
        self._build_inputs()
        self._build_loop_solve()
        self._build_episode_state()
        self._build_links(settings.comm_dropout, settings.comm_recovery)

    def _set_system(
        self,
        graph: Graph,
        s: _Settings,
        agents: AgentModels | None,
        plant: AgentModels | None,
        disturbance: Disturbance | None,
        leader: Leader | None,
        initial_state: np.ndarray | InitialState | None,
    ) -> None:
        """The system's description: sizes, time steps, models (checked against the graph), leader, settings."""
        N = graph.n_followers
        self.graph = graph
        self.order = n = int(s.order)
        self.n_followers = N
        self.n_envs = int(s.n_envs)
        self.dt = float(s.dt)
        self.substeps = int(s.substeps)
        self.h = self.dt / self.substeps
        self.integrator = s.integrator
        self.agents = agents if agents is not None else integrator_chain(N)
        self.plant = plant if plant is not None else self.agents
        for name, models in (("agents", self.agents), ("plant", self.plant)):
            if models.n_followers != N:
                raise ValueError(f"{name} describes {models.n_followers} followers; the graph has {N}")
            models.check_order(n)
        self.disturbance = disturbance if disturbance is not None else NoDisturbance()
        self.leader = leader if leader is not None else default_leader(n)
        if self.leader.x0.shape != (n,):
            raise ValueError(f"leader_state must have length n = {n}; got {self.leader.x0.shape[0]}")
        self.comm_delay = int(s.comm_delay)
        self.action_mode = s.action_mode
        self.input_hold = s.input_hold
        # What the physics holds over a control step: u itself (raw actions, or u computed from v at the
        # sample by the nominal model) or v, the transformation then running at the physics rate.
        self._holds_u = s.action_mode == "u" or s.input_hold == "u"
        self.action_bound = float(s.action_bound)
        self._initial_state = self._check_initial_state(initial_state)

    def _plan_physics(self, backend: str) -> None:
        """How the substeps run: the one-step transition, the compiled plan (or None: numpy) and its scratch."""
        n, B = self.order, self.n_envs
        # The transformation cancels f, g exactly when plant == nominal: skip them on the hot path.
        self._linear = not self._holds_u and self.plant is self.agents
        self._Phi, self._Gamma = zoh(n, self.h)
        self._plan, self.backend_reason = kernel.plan(
            integrator=self.integrator, action_mode="u" if self._holds_u else "v", agents=self.agents,
            plant=self.plant, disturbance=self.disturbance, order=n, backend=backend,
        )  # fmt: skip
        self._P: np.ndarray | None = None  # the disturbance's parameters stacked for the kernel
        self._work = np.empty(kernel.work_size(n, B) if self._plan is not None else 0)

    def _build_coupling(self) -> None:
        """The coupling matrices M_e, A and the padded state, error and neighbour-input buffers."""
        graph, N, n, B = self.graph, self.n_followers, self.order, self.n_envs
        # Two sparse-or-dense products give the coupling of every environment at once. S stacks the
        # follower states and the leader's (row N), so e^f = -((L + M_b) (x) I_n) x + (b (x) I_n) x_l
        # (eq. eq-aux) is M_e S with M_e = [-(L + M_b), b] (N x (N+1)); the inputs the neighbours read
        # sit in their own buffer and sum_j a_ij v_j is A V. Every product has >= 2 columns (a one-column
        # product would switch BLAS kernels and break bit-for-bit independence of the batch size), so
        # a single environment pads its buffers with one unused column.
        b_col = graph.leader_weights.astype(float)[:, None]
        if graph.is_sparse:
            self._A = sp.csr_array(graph.adjacency, dtype=float)
            self._M = sp.hstack([-sp.csr_array(graph.pinned_laplacian, dtype=float), sp.csr_array(b_col)], format="csr")
            self._M.sort_indices()
            self._A.sort_indices()
        else:
            self._A = np.ascontiguousarray(graph.adjacency, dtype=float)
            self._M = np.hstack([-np.asarray(graph.pinned_laplacian, dtype=float), b_col])
        self._beta = graph.beta.astype(float)
        self._b = b_col
        cols = max(n * B, 2)
        self._S_buf = np.zeros((N + 1, cols))
        self._E_buf = np.zeros((N, cols))
        self._slot_buf = np.zeros((N, max(B, 2)))  # the buffered inputs the neighbours read
        self._nbr_buf = np.zeros((N, max(B, 2)))
        self._leader_moves = False
        self._E0 = np.zeros((N, n, B))

    def _build_inputs(self) -> None:
        """The action and input buffers (aliased where they coincide), their views, the delay ring buffer."""
        N, B = self.n_followers, self.n_envs
        action_mode, comm_delay = self.action_mode, self.comm_delay
        # The action as given (v or u, after clipping) and the auxiliary input v it amounts to. With the
        # default v actions and a one-step buffer all three are one array: the buffer slot of S.
        self._v_is_slot = action_mode == "v" and comm_delay == 1
        self._U_own = None if self._v_is_slot else np.zeros((N, B))
        self._V_own = None if (action_mode == "v" and comm_delay != 0) else np.zeros((N, B))
        self._U_held = np.zeros((N, B)) if (action_mode == "v" and self.input_hold == "u") else None
        self._make_views()
        self._rho = np.zeros((N, B))
        self._clipped = np.zeros((N, B), dtype=bool)
        self._any_clipped = self._clipped_dirty = False
        self._vbuf = np.zeros((comm_delay, N, B)) if comm_delay > 1 else None

    def _build_loop_solve(self) -> None:
        """With ``comm_delay=0``: the factorization of L + M that solves the loop of Remark 3, and its buffers."""
        graph, N, B = self.graph, self.n_followers, self.n_envs
        self._lu = None
        if self.comm_delay == 0:
            # The right-hand side is padded to >= 2 columns, as the products are: a one-column solve takes
            # another LAPACK path and would break bit-for-bit independence of the batch size.
            self._rhs_buf = np.zeros((N, max(B, 2)))
            self._solve_out = np.zeros((N, max(B, 2)))
            if graph.is_sparse:
                self._lu = spla.splu(sp.csc_matrix(graph.pinned_laplacian))
            else:
                lu, piv = sla.lu_factor(np.asarray(graph.pinned_laplacian, dtype=float))
                self._lu = (np.ascontiguousarray(lu), piv.astype(np.int32))  # the compiled solve reads it too

    def _build_episode_state(self) -> None:
        """Step counters and clocks, scratch, the disturbance's parameters and the per-environment generators."""
        N, n, B = self.n_followers, self.order, self.n_envs
        self._vpos = 0
        self._k = np.zeros(B, dtype=np.int64)
        self._k_max = 0  # the largest entry of _k: whether any environment can be at its time limit
        self._t = np.zeros(B)
        self._tmp = np.empty((N, max(n - 1, 1), B))
        self._tmp_w = np.empty((N, B))
        self._params = {key: np.zeros((N, B)) for key in self.disturbance.sample(np.random.default_rng(0), N)}
        self._rngs = [np.random.default_rng() for _ in range(B)]

    def _build_links(self, comm_dropout: float, comm_recovery: float | None) -> None:
        """The links' packet-dropout channel (:class:`ptc_env.links.LinkChannel`), or None without losses."""
        self.comm_dropout = comm_dropout
        lossy = comm_dropout > 0.0 and link_matrix(self.graph).nnz > 0  # p = 0 or no links: nothing at all
        self.comm_recovery = comm_recovery
        self._links = (
            LinkChannel(self.graph, comm_dropout, self.n_envs, self.comm_delay, comm_recovery) if lossy else None
        )
        self._dropout = self._links is not None

    # Views into the buffers. A copy (deepcopy, pickle) would turn every view into an array of its own
    # and the simulator would silently step arrays its read-outs never see, so views are never copied:
    # they are dropped from the state and rebuilt from the buffers.
    _VIEWS = (
        "_S", "_X", "_XL", "_E", "_slot", "_nbr", "_X_lo", "_X_hi", "_X_last", "_U", "_V",
        "_x_out", "_e_out", "_v_out", "_nbr_out",
    )  # fmt: skip

    def _make_views(self) -> None:
        N, n, B = self.n_followers, self.order, self.n_envs
        self._S = self._S_buf[:, : n * B].reshape(N + 1, n, B)
        self._X = self._S[:N]
        self._XL = self._S[N]
        self._E = self._E_buf[:, : n * B].reshape(N, n, B)
        self._slot = self._slot_buf[:, :B]
        self._nbr = self._nbr_buf[:, :B]
        self._X_lo, self._X_hi, self._X_last = self._X[:, : n - 1], self._X[:, 1:n], self._X[:, n - 1]
        self._U = self._slot if self._U_own is None else self._U_own
        self._V = self._U if self._V_own is None else self._V_own
        # The read-outs' environment-first views, made once (a property is read several times per step).
        self._x_out, self._e_out = self._X.transpose(2, 0, 1), self._E.transpose(2, 0, 1)
        self._v_out, self._nbr_out = self._V.T, self._nbr.T

    def __getstate__(self) -> dict:
        state = {k: v for k, v in self.__dict__.items() if k not in self._VIEWS}
        if self._lu is not None and not isinstance(self._lu, tuple):  # scipy's SuperLU does not pickle
            state["_lu"] = "sparse"
        state["_work"] = self._work.size  # the compiled loop's scratch: no state, made again on arrival
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        if isinstance(self._lu, str):
            self._lu = spla.splu(sp.csc_matrix(self.graph.pinned_laplacian))
        self._work = np.empty(self._work)
        self._make_views()

    def _solve_loop(self, rhs: np.ndarray) -> np.ndarray:
        """(L + M)^{-1} rhs for ``rhs`` ``(N, B)``, through the padded buffer (never a one-column solve)."""
        B = self.n_envs
        self._rhs_buf[:, :B] = rhs
        if isinstance(self._lu, tuple) and self._plan is not None:
            out = self._solve_out  # the same factors, without LAPACK's thread pool (kernel.lu_solve)
            kernel.lu_solve(self._lu[0], self._lu[1], self._rhs_buf, out, B)
        elif isinstance(self._lu, tuple):
            out = sla.lu_solve(self._lu, self._rhs_buf, check_finite=False)  # inf must diverge, not raise
        else:
            out = self._lu.solve(self._rhs_buf)
        return out[:, :B]

    @property
    def links(self) -> tuple[np.ndarray, np.ndarray]:
        """``(receivers, senders)`` of the links j -> i (a_ij != 0) that ``comm_dropout`` acts on, ``(L,)``
        each, in the order of :attr:`received` and :attr:`dropped` (by receiver, then sender)."""
        A = link_matrix(self.graph)
        return np.repeat(np.arange(self.n_followers), np.diff(A.indptr)), np.asarray(A.indices, dtype=np.intp)

    @property
    def received(self) -> np.ndarray:
        """h_ij, the last value received on each link, ``(B, L)`` (zeros without dropouts: nothing is held)."""
        if not self._dropout:
            return np.zeros((self.n_envs, self.links[0].size))
        return self._links.held[:, : self.n_envs].T.copy()

    @property
    def dropped(self) -> np.ndarray:
        """Which links lost their message at the last step, ``(B, L)`` bool (all False after a reset)."""
        if not self._dropout:
            return np.zeros((self.n_envs, self.links[0].size), dtype=bool)
        return self._links.last.T.copy()

    @property
    def dropped_messages(self) -> np.ndarray:
        """Messages lost on each follower's incoming links since its episode began, ``(B, N)`` int."""
        if not self._dropout:
            return np.zeros((self.n_envs, self.n_followers), dtype=np.int64)
        return self._links.messages_lost().T

    # ------------------------------------------------------------------ setup
    def _check_initial_state(self, init: np.ndarray | InitialState | None) -> InitialState:
        N, n = self.n_followers, self.order
        if init is None:
            return UniformInitialState(-2.0, 2.0, (N, n))
        if callable(init):
            return init
        arr = np.asarray(init, dtype=float)
        if arr.shape != (N, n) or not np.all(np.isfinite(arr)):
            raise ValueError(
                f"initial_state must be a finite array of shape (N, n) = ({N}, {n}); got shape {arr.shape}"
            )
        return FixedInitialState(arr)

    def seed(self, seeds: int | Sequence[int] | None) -> None:
        """Per-environment generators: an int s seeds environment b with s + b; a sequence gives each its own."""
        if seeds is None or isinstance(seeds, (int, np.integer)):
            self._rngs = [np.random.default_rng(None if seeds is None else int(seeds) + b) for b in range(self.n_envs)]
        else:
            seeds = list(seeds)
            if len(seeds) != self.n_envs:
                raise ValueError(f"seeds must have one entry per environment ({self.n_envs}); got {len(seeds)}")
            self._rngs = [np.random.default_rng(s) for s in seeds]

    def reset(
        self,
        env_ids: Sequence[int] | np.ndarray | None = None,
        *,
        seeds: Sequence[int | None] | None = None,
        x0: np.ndarray | None = None,
    ) -> None:
        """Start new episodes in ``env_ids`` (default all). ``seeds[i]`` reseeds env ``env_ids[i]``;
        ``x0`` ``(len(env_ids), N, n)`` overrides the initial-state sampler."""
        ids = np.arange(self.n_envs) if env_ids is None else np.asarray(env_ids, dtype=int).reshape(-1)
        if seeds is not None:
            for b, s in zip(ids, seeds, strict=True):
                if s is not None:
                    self._rngs[b] = np.random.default_rng(s)
        N, n = self.n_followers, self.order
        for pos, b in enumerate(ids):
            rng = self._rngs[b]
            state = self._initial_state(rng) if x0 is None else x0[pos]
            state = np.asarray(state, dtype=float)
            if state.shape != (N, n) or not np.all(np.isfinite(state)):
                raise ValueError(f"initial state must be a finite array of shape ({N}, {n}); got shape {state.shape}")
            self._X[:, :, b] = state
            for key, val in self.disturbance.sample(rng, N).items():
                self._params[key][:, b] = val
            if self._dropout:  # this episode's losses: a generator of their own, seeded from the episode's
                self._links.seed(b, self.episode_generator(b))
        self._XL[:, ids] = self.leader.x0[:, None]
        self._k[ids] = 0
        self._k_max = int(self._k.max())
        self._t[ids] = 0.0
        self._slot[:, ids] = 0.0
        if self._vbuf is not None:
            self._vbuf[:, :, ids] = 0.0
        self._V[:, ids] = 0.0
        self._U[:, ids] = 0.0
        if self._U_held is not None:
            self._U_held[:, ids] = 0.0
        if self._dropout:
            self._links.reset(ids)
        self._clipped[:, ids] = False
        self._any_clipped = self._clipped_dirty = bool(self._clipped.any())
        self._leader_moves = self.leader.u_l is not None or bool(self.order > 1 and self._XL[1:].any())
        self._update_coupling()
        self._E0[:, :, ids] = self._E[:, :, ids]
        self._rho[:, ids] = self._disturbance_at(self._t)[:, ids]
        self._P = None

    def episode_generator(self, b: int) -> np.random.Generator:
        """A generator of environment b's own, seeded from its episode generator: for what a layer above the
        physics draws per episode (measurement noise), so that the episode's seed reproduces it too."""
        return np.random.default_rng(int(self._rngs[b].integers(2**63)))

    # --------------------------------------------------------------- physics
    def _update_coupling(self) -> None:
        """Consensus errors e_i^f (eq. follower_error) and neighbour input sums: M_e S and A V."""
        product(self._M, self._S_buf, self._E_buf)
        if self._dropout and self.comm_delay:  # what was received: sum_j a_ij h_ij
            self._links.received_sum(self._nbr_buf)
        else:
            product(self._A, self._slot_buf, self._nbr_buf)

    def _disturbance_at(self, t: np.ndarray) -> np.ndarray:
        if self.disturbance.is_zero:
            return np.zeros((self.n_followers, self.n_envs))
        return np.broadcast_to(self.disturbance.value(t, self._params), (self.n_followers, self.n_envs))

    def _w(self, X: np.ndarray, t: np.ndarray) -> np.ndarray:
        """The last chain state's derivative x_in' under the held action at time t."""
        rho = None if self.disturbance.is_zero else self._disturbance_at(t)
        if self._linear:
            return self._V if rho is None else self._V + rho
        fp, gp = self.plant.f_g(X)
        if not self._holds_u:
            fn, gn = self.agents.f_g(X) if self.plant is not self.agents else (fp, gp)
            u = (self._V - fn) / gn  # eq. CLtransformation
        else:
            u = self._u_phys
        w = fp + gp * u
        return w if rho is None else w + rho

    def _advance_chain(self, X: np.ndarray, w: np.ndarray | float, tmp: np.ndarray | None = None) -> None:
        """One step of length h of x' = A x + B w with w held (euler or exact ZOH), in place."""
        n, h = self.order, self.h
        if self.integrator == "euler":
            if X is self._X:  # the followers: views and scratch prepared once
                if n > 1:
                    np.add(self._X_lo, np.multiply(self._X_hi, h, out=tmp), out=self._X_lo)
                np.add(self._X_last, np.multiply(w, h, out=self._tmp_w), out=self._X_last)
                return
            if n > 1:
                X[:, : n - 1] += h * X[:, 1:n]
            X[:, n - 1] += h * w
        else:  # exact: ascending i only reads the not-yet-updated x_j, j > i
            Phi, Gamma = self._Phi, self._Gamma
            for i in range(n):
                for j in range(i + 1, n):
                    X[:, i] += Phi[i, j] * X[:, j]
                X[:, i] += Gamma[i] * w

    def _rk4(self, X: np.ndarray, t: np.ndarray, wfun: Callable[[np.ndarray, np.ndarray], np.ndarray]) -> None:
        h, n = self.h, self.order

        def deriv(Y: np.ndarray, tt: np.ndarray) -> np.ndarray:
            d = np.empty_like(Y)
            d[:, : n - 1] = Y[:, 1:n]
            d[:, n - 1] = wfun(Y, tt)
            return d

        Y = np.ascontiguousarray(X)
        k1 = deriv(Y, t)
        k2 = deriv(Y + 0.5 * h * k1, t + 0.5 * h)
        k3 = deriv(Y + 0.5 * h * k2, t + 0.5 * h)
        k4 = deriv(Y + h * k3, t + h)
        X += (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)

    @property
    def backend(self) -> str:
        """Which path runs the substeps: ``"numba"`` (compiled) or ``"numpy"``; ``backend_reason`` says why."""
        return "numpy" if self._plan is None else "numba"

    def _substeps_numpy(self) -> None:
        """The control step's physics in numpy (the reference the compiled loop reproduces)."""
        X = self._X
        for s in range(self.substeps):
            t = self._t if s == 0 else (self._k + s / self.substeps) * self.dt
            if self.integrator == "rk4":
                self._rk4(X, t, self._w)
                continue
            if not self._linear:
                w = self._w(X, t)
            elif self.disturbance.is_zero:
                w = self._V
            else:
                w = self._V + (self._rho if s == 0 else self._disturbance_at(t))
            self._advance_chain(X, w, self._tmp)
        if self._leader_moves:  # uncoupled from the followers within a step: its own loop, the same values
            self._leader_substeps_numpy()

    def _leader_substeps_numpy(self) -> None:
        """The leader's substeps under its input u_l(t) (eq. dyn_leader), in numpy."""
        XL = self._XL[None]
        for s in range(self.substeps):
            t = self._t if s == 0 else (self._k + s / self.substeps) * self.dt
            if self.integrator == "rk4":
                self._rk4(XL, t, lambda Y, tt: self.leader.input(tt)[None])
            else:
                self._advance_chain(XL, self.leader.input(t)[None])

    def _substeps_compiled(self) -> None:
        """The control step's physics in one compiled call (:mod:`ptc_env.kernel`); a leader input stays numpy."""
        N, n, B = self.n_followers, self.order, self.n_envs
        plan = self._plan
        if self._P is None:
            keys = plan.keys
            self._P = np.stack([self._params[key] for key in keys]) if keys else np.zeros((1, 1, 1))
        # The kernel indexes [i, b] of whole buffers: the slot's padded buffer rather than its view.
        V = self._slot_buf if self._V is self._slot else self._V
        U = self._u_phys
        U = self._slot_buf if U is self._slot else U
        kernel.advance(plan, self._S_buf, N, B, n, V, U, self._P, self._t, self._k, self.dt, self.substeps,
                       self._Phi, self._Gamma, self._work)  # fmt: skip
        if not self._leader_moves:
            return
        if self.leader.u_l is None:  # a free chain: the same loop with w = 0
            zero = np.zeros((1, max(B, 2)))
            kernel.advance(kernel.free_chain(plan), self._S_buf[N:], 1, B, n, zero, zero, self._P, self._t,
                           self._k, self.dt, self.substeps, self._Phi, self._Gamma, self._work)  # fmt: skip
        else:
            self._leader_substeps_numpy()

    def step(self, action: np.ndarray) -> None:
        """Advance every environment by one control period under ``action`` ``(B, N)``."""
        U = np.asarray(action, dtype=float)
        B, N = self.n_envs, self.n_followers
        if U.shape != (B, N):
            if U.size == B * N:
                U = U.reshape(B, N)
            else:
                raise ValueError(f"action must have shape (n_envs, n_followers) = ({B}, {N}); got {U.shape}")
        if U.size <= 32:  # small batches: plain Python beats numpy's reduction overhead
            vals = U.ravel().tolist()
            peak = max(map(abs, vals)) if all(map(math.isfinite, vals)) else math.nan
        else:
            peak = float(np.abs(U).max())
        if not math.isfinite(peak):
            bad = [f"follower_{i} (env {b})" for b, i in np.argwhere(~np.isfinite(U))[:5]]
            raise ValueError(f"non-finite action for {', '.join(bad)}: actions must be finite numbers")
        self._U[...] = U.T
        self._any_clipped = peak > self.action_bound
        if self._any_clipped:
            np.greater(np.abs(self._U), self.action_bound, out=self._clipped)
            np.clip(self._U, -self.action_bound, self.action_bound, out=self._U)
        elif self._clipped_dirty:
            self._clipped[...] = False
        self._clipped_dirty = self._any_clipped
        # The input neighbours will see: v itself (already there: _V aliases _U), or the v equivalent
        # to a raw u under the nominal model.
        if self.action_mode == "u":
            fn, gn = self.agents.f_g(self._X)
            np.add(fn, gn * self._U, out=self._V)
        elif self.comm_delay == 0:  # (L + M) v = diag(beta) a: the loop of Remark 3, solved exactly
            if self._dropout:  # ... with what was delivered (docs/simulator.md, "Packet dropouts")
                dropped = self._links.next_drops()
                self._V[...] = self._links.solve_loop(dropped, self._beta[:, None] * self._U)
            else:
                self._V[...] = self._solve_loop(self._beta[:, None] * self._U)
            if self.action_bound < np.inf and float(np.abs(self._V).max()) > self.action_bound:
                self._clipped |= np.abs(self._V) > self.action_bound
                self._any_clipped = self._clipped_dirty = True
                np.clip(self._V, -self.action_bound, self.action_bound, out=self._V)
            if self._dropout:
                self._links.deliver(self._V, dropped)
        if self._U_held is not None:  # u from v at the sample, held by the actuator (eq. CLtransformation)
            self._U_held[...] = self.agents.physical_input(self._X, self._V)
        if not self.disturbance.is_zero:
            self._rho[...] = self._disturbance_at(self._t)

        if self._plan is not None:
            self._substeps_compiled()
        else:
            self._substeps_numpy()
        if self.n_envs == 1:  # t = k dt as the array product below computes it (k < 2^53 converts exactly)
            k = int(self._k[0]) + 1
            self._k[0], self._t[0] = k, k * self.dt
        else:
            np.add(self._k, 1, out=self._k)
            np.multiply(self._k, self.dt, out=self._t)
        self._k_max += 1

        # Buffer: neighbours see the input of comm_delay steps ago.
        if self.comm_delay > 1:  # ring buffer of the last comm_delay inputs; neighbours read the oldest
            self._vpos = (self._vpos + 1) % self.comm_delay
            self._vbuf[self._vpos] = self._V
            self._slot[...] = self._vbuf[(self._vpos + 1) % self.comm_delay]
        elif self.comm_delay == 1 and not self._v_is_slot:
            self._slot[...] = self._V
        if self._dropout and self.comm_delay:  # the buffered values reach the links that did not lose them
            self._links.deliver(self._slot_buf, self._links.next_drops())
        self._update_coupling()

    # ------------------------------------------------------------ read-outs
    @property
    def t(self) -> np.ndarray:
        """Time of each environment, ``(B,)`` (computed as k * dt, no accumulated rounding)."""
        return self._t

    @property
    def steps(self) -> np.ndarray:
        return self._k

    @property
    def most_steps(self) -> int:
        """The largest step count of any environment (``int(steps.max())``, kept as the counts change)."""
        return self._k_max

    @property
    def x(self) -> np.ndarray:
        """Follower states ``(B, N, n)`` (a view)."""
        return self._x_out

    @property
    def leader_moves(self) -> bool:
        """Whether the leader's state can change this episode (an input u_l, or a nonzero derivative)."""
        return self._leader_moves

    @property
    def x_leader(self) -> np.ndarray:
        """Leader states ``(B, n)`` (a view)."""
        return self._XL.T

    @property
    def e(self) -> np.ndarray:
        """Consensus errors e_i^f(t) ``(B, N, n)`` (eq. follower_error; a view)."""
        return self._e_out

    @property
    def e0(self) -> np.ndarray:
        """Consensus errors at the start of the episode, e_i^f(0), ``(B, N, n)``."""
        return self._E0.transpose(2, 0, 1)

    @property
    def v(self) -> np.ndarray:
        """Auxiliary inputs applied over the last step ``(B, N)`` (for ``action_mode='u'``, the v equivalent)."""
        return self._v_out

    @property
    def applied_action(self) -> np.ndarray:
        """The last action after clipping ``(B, N)``."""
        return self._U.T

    @property
    def any_clipped(self) -> bool:
        """Whether any action of the last step was clipped."""
        return bool(self._any_clipped)

    @property
    def clipped(self) -> np.ndarray:
        """Which actions of the last step were clipped, ``(B, N)`` bool."""
        return self._clipped.T

    @property
    def rho(self) -> np.ndarray:
        """Disturbance at the start of the last step (after reset: at t = 0), ``(B, N)``."""
        return self._rho.T

    @property
    def neighbour_input(self) -> np.ndarray:
        """sum_j a_ij v_j(k - comm_delay), what agent i receives from its neighbours, ``(B, N)``; with
        ``comm_dropout``, sum_j a_ij h_ij of the last values received; 0 with ``comm_delay=0``."""
        return self._nbr_out

    @property
    def leader_feedforward(self) -> np.ndarray:
        """b_i u_l(t), ``(B, N)``."""
        if self.leader.u_l is None:
            return np.zeros((self.n_envs, self.n_followers))
        return (self._b * self.leader.input(self._t)[None, :]).T

    @property
    def beta(self) -> np.ndarray:
        """beta_i = b_i + sum_j a_ij (Theorem 1), ``(N,)``."""
        return self._beta

    def leader_relative_state(self) -> np.ndarray:
        """x_i - x_l ``(B, N, n)``: global information, only for observation fields that opt into it."""
        return (self._X - self._XL[None]).transpose(2, 0, 1)

    def disagreement(self) -> np.ndarray:
        """sum_j a_ij (x_j - x_i) ``(B, N, n)``: the leaderless error (:func:`ptc_env.graphs.disagreement`)."""
        return disagreement(self.graph.adjacency, self._X).transpose(2, 0, 1)

    def disturbance_params(self, env_id: int = 0) -> dict[str, np.ndarray]:
        """The disturbance's parameters of environment ``env_id`` for this episode, each ``(N,)`` (a copy)."""
        return {key: val[:, env_id].copy() for key, val in self._params.items()}

    @property
    def _u_phys(self) -> np.ndarray:
        """The u a held-input step applies: the raw action, or the one computed from v at the sample."""
        return self._U if self._U_held is None else self._U_held

    def physical_input(self) -> np.ndarray:
        """u_i applied to the plant over the last step (eq. CLtransformation at the step's end state; the held
        u itself when the actuator holds u), ``(B, N)``."""
        if self._holds_u:
            return self._u_phys.T.copy()
        return self.agents.physical_input(self._X, self._V).T

    def any_diverged(self, bound: float) -> bool:
        """Whether any environment diverged (cheaper than ``diverged(bound).any()``)."""
        return not float(np.abs(self._S).max()) <= bound

    def diverged(self, bound: float) -> np.ndarray:
        """Environments whose state is non-finite or exceeds ``bound`` in magnitude, ``(B,)`` bool."""
        if self.n_envs == 1:
            return np.array([self.any_diverged(bound)])
        peak = np.abs(self._S).max(axis=(0, 1))  # follower and leader states, not inputs
        return ~(peak <= bound)  # NaN compares False, so it counts as diverged
