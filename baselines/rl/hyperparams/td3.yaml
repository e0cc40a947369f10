# TD3 hyperparameters for ptc-env (see ppo.yaml for the resolution order). Off-policy with B * N slots.
version: 1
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
    learning_rate: 1.0e-3
    gamma: 0.99
    tau: 0.005
    train_freq: 1
    gradient_steps: 4
    policy_delay: 2
    action_noise: {type: normal, sigma: 0.1}
    policy_kwargs:
      net_arch: [128, 128]
scenarios:
  paper_g2: {}
  paper_g1: {}
  ring:
    env: {initial_range: [-2.0, 2.0]}
