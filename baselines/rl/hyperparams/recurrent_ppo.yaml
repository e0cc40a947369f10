# RecurrentPPO (sb3-contrib) hyperparameters for ptc-env (see ppo.yaml for the resolution order). The policy
# is PPO's with an LSTM in front of the actor and the critic: every slot (one follower) keeps its own
# hidden state through its episode, reset when the episode starts, so memory stays local to the agent.
# Bump `version` whenever a value changes (a new section changes none): it is recorded in every run's config.yaml.
version: 1
default:
  default_scenario: paper_g2
  timesteps: 1500000
  n_envs: 16                  # B; num_envs = B * N slots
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
  eval: {every: 250000, episodes: 16, seed: 10000}
  checkpoint_every: 500000
  algo:
    policy: MlpLstmPolicy
    n_steps: 120              # one 120-step episode of a benchmark task per rollout: 120 * 128 = 15360 samples
    batch_size: 3840
    n_epochs: 10
    learning_rate: 3.0e-4
    gamma: 0.99
    gae_lambda: 0.95
    clip_range: 0.2
    ent_coef: 0.0
    vf_coef: 0.5
    max_grad_norm: 0.5
    policy_kwargs:
      net_arch: {pi: [64], vf: [64]}
      activation_fn: tanh
      lstm_hidden_size: 64
      n_lstm_layers: 1
      shared_lstm: false
      enable_critic_lstm: true
      log_std_init: -1.0
scenarios:
  paper_g2: {}
  paper_g1: {}
  ring:
    env: {initial_range: [-2.0, 2.0]}
tasks:
  # Residuals with memory: the post-t_f reward of the disturbance-gain runs, a small reach and little
  # exploration (through the buffer the neighbours' loop is easily destabilized), the one-step estimate.
  consensus_delayed_v0:
    timesteps: 1500000
    residual_scale: 1.0
    residual_features: [disturbance_estimate]
    env:
      reward: {w_pre: 0.0, w_post: 30.0, w_effort: 0.01}
    eval: {every: 150000, episodes: 32, seed: 10000}
    algo:
      policy_kwargs: {log_std_init: -3.0}
  consensus_disturbed_v0:
    timesteps: 1500000
    residual_scale: 1.0
    residual_features: [disturbance_estimate]
    env:
      reward: {w_pre: 0.0, w_post: 30.0, w_effort: 0.01}
    eval: {every: 150000, episodes: 32, seed: 10000}
    algo:
      policy_kwargs: {log_std_init: -3.0}
  # Memory where it can filter: the noisy task's residual sees only the observation row (its LSTM can average
  # the noisy samples); the post-t_f reward and the validation-episode evaluations of ppo.yaml's section.
  consensus_noisy_v0:
    timesteps: 1500000
    residual_scale: 1.0
    residual_features: []
    env:
      reward: {w_pre: 0.0, w_post: 30.0, w_effort: 0.01}
    eval: {every: 150000, episodes: 32, seed: 500000}
    algo:
      policy_kwargs: {log_std_init: -2.0}
