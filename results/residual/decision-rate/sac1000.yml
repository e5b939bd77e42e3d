ehss_gym/EHSS-Residual-v0:
  batch_size: 256
  buffer_size: 300000
  ehss_gym:
    checkpoint_freq: 5000
    critic_burn_in: 2000
    eval_envs: 8
    initial_log_std: -3.0
    residual:
      decision_rate: 1000
      scale: 0.1
    warm_start: 10000
  ent_coef: auto
  gamma: 0.995
  gradient_steps: 1
  learning_rate: 0.0003
  learning_starts: 0
  n_envs: 4
  n_timesteps: 100000
  policy: MlpPolicy
  policy_kwargs:
    net_arch:
    - 64
    - 64
  target_entropy: -3.0
  tau: 0.005
  train_freq: 1
