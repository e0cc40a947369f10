# SAC hyperparameters for ptc-env (see ppo.yaml for the resolution order). Off-policy with B * N slots:
# every vectorized step stores B * N transitions, so gradient_steps scales the updates per step.
version: 2
default:
  default_scenario: paper_g2
  timesteps: 1000000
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
  normalize: {norm_obs: true, norm_reward: true, clip_obs: 10.0, clip_reward: 10.0}
  residual_scale: 2.0
  eval: {every: 100000, episodes: 16, seed: 10000}
  checkpoint_every: 250000
  algo:
    policy: MlpPolicy
    buffer_size: 1000000
    learning_starts: 10000
    batch_size: 512
    learning_rate: 3.0e-4
    gamma: 0.99
    tau: 0.005
    train_freq: 1
    gradient_steps: 4
    ent_coef: auto
    policy_kwargs:
      net_arch: [128, 128]
scenarios:
  paper_g2: {}
  paper_g1: {}
  ring:
    env: {initial_range: [-2.0, 2.0]}
tasks:
  # The disturbance-gain residual on tbg_sampled (train --residual tbg_sampled): a gain on the agent's own
  # one-step disturbance estimates, scheduled by a network of tau alone.
  # Budget: 150 k slot-steps (one gradient step per transition; training times: docs/benchmark.md).
  consensus_disturbed_v0:
    timesteps: 150000
    n_envs: 4
    residual_scale: 4.0
    residual_form: disturbance_gain
    residual_history: 3
    residual_features: []
    residual_network_fields: [tau]
    residual_show_estimates: false
    env:
      reward: {w_pre: 0.0, w_post: 30.0, w_effort: 0.01}
    eval: {every: 25000, episodes: 32, seed: 10000}
    algo:
      learning_starts: 5000
      batch_size: 256
      gradient_steps: 32      # B * N = 32 transitions per step
      policy_kwargs:
        net_arch: [64, 64]
