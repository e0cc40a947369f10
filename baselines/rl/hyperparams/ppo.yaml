# PPO hyperparameters for ptc-env (parameter sharing: every follower of every env is one SB3 slot).
# Resolution order: default <- tasks[<task>] or scenarios[<scenario>] <- train(hyperparams=...) <- env keyword
# arguments. On a benchmark task (train --task) only the env keys a learner chooses are read from `env`
# (observation fields and dtype, reward, normalize_actions); the task fixes the rest.
# Bump `version` whenever a value changes (a new section changes none): it is recorded in every run's config.yaml.
version: 2
default:
  default_scenario: paper_g2
  timesteps: 6000000          # training speed: docs/performance.md
  n_envs: 16                  # B; num_envs = B * N slots
  torch_threads: 1            # faster than 2 on a 2-core machine, the simulator wants the other (docs/measurements.md)
  # Training episodes: coarse control (60 steps), finite actuator bound so actions can be normalized.
  env:
    dt: 0.1
    t_f: 5.0
    horizon: 6.0              # 1.2 t_f
    integrator: exact         # zero-order hold of the chain: coarse dt without Euler error
    action_bound: 10.0
    normalize_actions: true
    initial_state: uniform
  normalize: {norm_obs: true, norm_reward: true, clip_obs: 10.0, clip_reward: 10.0}
  residual_scale: 2.0         # residual mode: |learned correction| <= residual_scale (in units of v)
  eval: {every: 250000, episodes: 16, seed: 10000}
  checkpoint_every: 1000000
  algo:
    policy: MlpPolicy
    n_steps: 120              # two 60-step episodes per rollout; 120 * 128 slots = 15360 samples
    batch_size: 3840          # >= 1024: PPO is bound by the simulator, not by gradient steps
    n_epochs: 10
    learning_rate: 3.0e-4
    gamma: 0.99
    gae_lambda: 0.95
    clip_range: 0.2
    ent_coef: 0.0
    vf_coef: 0.5
    max_grad_norm: 0.5
    policy_kwargs:
      net_arch: {pi: [64, 64], vf: [64, 64]}
      activation_fn: tanh
      log_std_init: -1.0
scenarios:
  paper_g2: {}
  paper_g1: {}
  ring:
    env: {initial_range: [-2.0, 2.0]}
tasks:
  # Residual on tbg_sampled with the one-step disturbance estimate as a feature (train --residual tbg_sampled).
  consensus_disturbed_v0:
    timesteps: 1500000
    n_envs: 16
    residual_scale: 3.0
    residual_features: [disturbance_estimate]
    env:
      reward: {w_pre: 0.1, w_post: 10.0, w_effort: 0.01}
    eval: {every: 150000, episodes: 32, seed: 10000}
  consensus_delayed_v0:
    timesteps: 1500000
    n_envs: 16
    residual_scale: 3.0
    residual_features: [disturbance_estimate]
    env:
      reward: {w_pre: 0.1, w_post: 10.0, w_effort: 0.01}
    eval: {every: 150000, episodes: 32, seed: 10000}
  # The tasks that break a planner's assumption: the post-t_f reward, a reach of 1 in v, little exploration,
  # and the training-time evaluations on 32 of the task's validation episodes (the curves a run is judged on).
  consensus_noisy_v0:
    timesteps: 3000000
    n_envs: 16
    residual_scale: 1.0
    residual_features: []
    env:
      reward: {w_pre: 0.0, w_post: 30.0, w_effort: 0.01}
    eval: {every: 150000, episodes: 32, seed: 500000}
    algo:
      policy_kwargs: {log_std_init: -2.0}
  consensus_saturated_v0:
    timesteps: 3000000
    n_envs: 16
    residual_scale: 1.0
    residual_features: [disturbance_estimate]
    env:
      reward: {w_pre: 0.0, w_post: 30.0, w_effort: 0.01}
    eval: {every: 150000, episodes: 32, seed: 500000}
    algo:
      policy_kwargs: {log_std_init: -2.0}
  consensus_held_input_v0:
    timesteps: 3000000
    n_envs: 16
    residual_scale: 1.0
    residual_features: [disturbance_estimate]
    env:
      reward: {w_pre: 0.0, w_post: 30.0, w_effort: 0.01}
    eval: {every: 150000, episodes: 32, seed: 500000}
    algo:
      policy_kwargs: {log_std_init: -2.0}
  consensus_outage_v0:
    timesteps: 3000000
    n_envs: 16
    residual_scale: 1.0
    residual_features: [disturbance_estimate]
    env:
      reward: {w_pre: 0.0, w_post: 30.0, w_effort: 0.01}
    eval: {every: 150000, episodes: 32, seed: 500000}
    algo:
      policy_kwargs: {log_std_init: -2.0}
