algo: ppo
seed: 2
timesteps: 20000000
timesteps_planned: 20014080
timesteps_note: 'training for 20,014,080 timesteps, not the 20,000,000 asked: SB3
  trains in whole rollouts of n_steps = 120 steps x 128 slots = 15,360 timesteps'
n_envs: 16
num_slots: 128
residual: null
task:
  name: consensus_outage_v0
  version: 0
  description: 'as nominal, links failing (p 0.05/step) and recovering (p 0.1/step):
    outages'
  config:
    scenario: paper_g2
    t_f: 5.0
    horizon: 6.0
    dt: 0.05
    initial_state: uniform
    initial_range:
    - -2.0
    - 2.0
    comm_delay: 0
    action_bound: 50.0
    integrator: exact
    disturbance: none
    comm_dropout: 0.05
    comm_recovery: 0.1
  episodes: 100
  seed: 1000000
  validation_episodes: 100
  validation_seed: 500000
  eps:
  - 0.01
  - 0.0001
  train_task: consensus_outage_v0
env:
  kwargs:
    scenario: paper_g2
    t_f: 5.0
    horizon: 6.0
    dt: 0.05
    initial_state: uniform
    initial_range:
    - -2.0
    - 2.0
    comm_delay: 0
    action_bound: 50.0
    integrator: exact
    disturbance: none
    comm_dropout: 0.05
    comm_recovery: 0.1
    normalize_actions: true
    reward:
      w_pre: 0.0
      w_post: 30.0
      w_effort: 0.01
    obs_dtype: float32
  resolved:
    scenario: paper_g2
    n_followers: 8
    order: 3
    t_f: 5.0
    dt: 0.05
    substeps: 1
    integrator: exact
    horizon: 6.0
    max_steps: 120
    comm_delay: 0
    comm_dropout: 0.05
    disturbance: none
    initial_state: uniform
    initial_range:
    - -2.0
    - 2.0
    action_mode: v
    action_bound: 50.0
    normalize_actions: true
    observation_fields:
    - e
    - e0
    - t
    - tau
    - neighbour_input
    - leader_feedforward
    - beta
    obs_dtype: float32
    reward:
      w_pre: 0.0
      w_post: 30.0
      w_effort: 0.01
      divergence_penalty: 100.0
    graph:
      adjacency:
      - - 0.0
        - 0.0
        - 0.0
        - 0.0
        - 0.0
        - 0.0
        - 1.0
        - 0.0
      - - 1.0
        - 0.0
        - 0.0
        - 0.0
        - 0.0
        - 0.0
        - 0.0
        - 0.0
      - - 1.0
        - 0.0
        - 0.0
        - 0.0
        - 0.0
        - 0.0
        - 0.0
        - 0.0
      - - 0.0
        - 0.0
        - 1.0
        - 0.0
        - 0.0
        - 0.0
        - 0.0
        - 0.0
      - - 0.0
        - 0.0
        - 0.0
        - 1.0
        - 0.0
        - 0.0
        - 0.0
        - 0.0
      - - 0.0
        - 0.0
        - 0.0
        - 0.0
        - 0.0
        - 0.0
        - 1.0
        - 0.0
      - - 0.0
        - 0.0
        - 1.0
        - 0.0
        - 0.0
        - 0.0
        - 0.0
        - 0.0
      - - 0.0
        - 1.0
        - 0.0
        - 0.0
        - 0.0
        - 0.0
        - 0.0
        - 0.0
      leader_weights:
      - 1.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
    divergence_bound: 1000000.0
observation:
  fields:
  - e
  - e0
  - t
  - tau
  - neighbour_input
  - leader_feedforward
  - beta
  size: 11
  slices:
    e:
    - 0
    - 3
    e0:
    - 3
    - 6
    t:
    - 6
    - 7
    tau:
    - 7
    - 8
    neighbour_input:
    - 8
    - 9
    leader_feedforward:
    - 9
    - 10
    beta:
    - 10
    - 11
hyperparams:
  default_scenario: paper_g2
  timesteps: 20000000
  n_envs: 16
  torch_threads: 1
  env:
    dt: 0.1
    t_f: 5.0
    horizon: 6.0
    integrator: exact
    action_bound: 10.0
    normalize_actions: true
    initial_state: uniform
    reward:
      w_pre: 0.0
      w_post: 30.0
      w_effort: 0.01
  normalize:
    norm_obs: true
    norm_reward: true
    clip_obs: 10.0
    clip_reward: 10.0
  residual_scale: 1.0
  eval:
    every: 1000000
    episodes: 32
    seed: 500000
  checkpoint_every: 1000000
  algo:
    policy: MlpPolicy
    n_steps: 120
    batch_size: 3840
    n_epochs: 10
    learning_rate: 0.0003
    gamma: 0.99
    gae_lambda: 0.95
    clip_range: 0.2
    ent_coef: 0.0
    vf_coef: 0.5
    max_grad_norm: 0.5
    policy_kwargs:
      net_arch:
        pi:
        - 64
        - 64
        vf:
        - 64
        - 64
      activation_fn: tanh
      log_std_init: -3.0
  residual_features:
  - disturbance_estimate
  version: 2
  file: ppo.yaml
  scenario: consensus_outage_v0
hyperparams_file: ppo.yaml
hyperparams_version: 2
versions:
  ptc_env: 0.1.0
  stable_baselines3: 2.9.2
  torch: 2.13.0+cpu
  numpy: 2.4.6
  gymnasium: 1.4.0
  python: 3.11.7
resumed_from: null
timesteps_history:
- timesteps: 20000000
  set_by: created
