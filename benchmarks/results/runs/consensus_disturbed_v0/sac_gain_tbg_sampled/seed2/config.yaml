algo: sac
seed: 2
timesteps: 150000
n_envs: 4
num_slots: 32
residual:
  base: tbg_sampled
  scale: 4.0
  gains: {}
  features: []
  form: disturbance_gain
  history: 3
  network_fields:
  - tau
  show_estimates: false
task:
  name: consensus_disturbed_v0
  version: 0
  description: as nominal, with the paper's disturbance alpha_i (1 + sin 5t); RK4
    1 ms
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
    integrator: rk4
    disturbance: paper
    substeps: 50
  episodes: 100
  seed: 1000000
  eps:
  - 0.01
  - 0.0001
  train_task: consensus_disturbed_v0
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
    integrator: rk4
    disturbance: paper
    substeps: 50
    normalize_actions: true
    reward:
      w_pre: 0.0
      w_post: 30.0
      w_effort: 0.01
    observation_fields:
    - e
    - e0
    - t
    - tau
    - neighbour_input
    - leader_feedforward
    - beta
  resolved:
    scenario: paper_g2
    n_followers: 8
    order: 3
    t_f: 5.0
    dt: 0.05
    substeps: 50
    integrator: rk4
    horizon: 6.0
    max_steps: 120
    comm_delay: 0
    comm_dropout: 0.0
    disturbance: paper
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
    obs_dtype: float64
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
  timesteps: 150000
  n_envs: 4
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
  residual_scale: 4.0
  eval:
    every: 25000
    episodes: 32
    seed: 10000
  checkpoint_every: 250000
  algo:
    policy: MlpPolicy
    buffer_size: 1000000
    learning_starts: 5000
    batch_size: 256
    learning_rate: 0.0003
    gamma: 0.99
    tau: 0.005
    train_freq: 1
    gradient_steps: 32
    ent_coef: auto
    policy_kwargs:
      net_arch:
      - 64
      - 64
  residual_form: disturbance_gain
  residual_history: 3
  residual_features: []
  residual_network_fields:
  - tau
  residual_show_estimates: false
  version: 2
  file: sac.yaml
  scenario: consensus_disturbed_v0
hyperparams_file: sac.yaml
hyperparams_version: 2
versions:
  ptc_env: 0.1.0
  stable_baselines3: 2.9.2
  torch: 2.13.0+cpu
  numpy: 2.4.6
  gymnasium: 1.4.0
  python: 3.11.7
resumed_from: null
