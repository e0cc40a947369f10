"""Step the environment in code with a prescribed-time controller written from the observation alone.

    python examples/step_env.py

The linear TBG protocol (Theorem 1, eq. controller_lin) needs only what each agent observes: its
consensus error e_i, the initial error e_i(0), the clock, the neighbours' buffered inputs, the leader
feed-forward and beta_i. The packaged version (any order, validated gains) is
``baselines.make_policy("tbg_linear", env)``.
"""

import numpy as np

import ptc_env
from ptc_env.tbg import TBG

env = ptc_env.parallel_env(scenario="paper_g2", dt=1e-3)  # the paper's graph and Table 1, coarser step
layout = env.observation_layout
tbg = TBG(env.config.order, env.config.t_f)
K_fr = np.array([1.0, 2.0])

observations, infos = env.reset(seed=0)
while env.agents:
    actions = {}
    for agent, o in observations.items():
        e, e0, t = o[layout["e"]], o[layout["e0"]], o[layout["t"]][0]
        xi = e - tbg.H(t) @ e0  # tracking error w.r.t. the TBG reference (eq. tracking_error_TBG_STC)
        num = o[layout["leader_feedforward"]][0] + o[layout["neighbour_input"]][0] - tbg.K_t(t) @ e0 + K_fr @ xi[1:]
        actions[agent] = np.array([num / o[layout["beta"]][0]])
    observations, rewards, terminations, truncations, infos = env.step(actions)

print(f"t = {infos['follower_0']['t']:.3f} s, ||e_i^f|| per agent:")
print({a: f"{i['error_norm']:.2e}" for a, i in infos.items()})
print("state (followers then leader):", np.round(env.state(), 4))
