# Soft Actor-Critic on the residual task, in rl-baselines3-zoo's format (see agents/train.py for the
# ehss_gym keys). Small network: about 150 gradient updates/s on one CPU thread.
ehss_gym/EHSS-Residual-v0:
  n_timesteps: 100000
  n_envs: 4
  policy: MlpPolicy
  learning_rate: 3.0e-4
  buffer_size: 300000
  batch_size: 256
  learning_starts: 0      # no uniform random actions: the residual starts at zero and explores a little
  gamma: 0.995           # a 0.2 s horizon at 1000 decisions/s
  tau: 0.005
  train_freq: 1
  gradient_steps: 1
  ent_coef: auto
  target_entropy: -3.0    # std of about 0.01 before squashing, 1 % of the residual's range
  policy_kwargs:
    net_arch: [64, 64]
  env_kwargs:
    residual: {scale: 0.1, decision_rate: 1000}

# ehss-gym train's own settings (agents/train.py); rl_zoo3 reads the env's entry alone
ehss_gym:
  initial_log_std: -3.0
  warm_start: 10000
  critic_burn_in: 2000
  eval_envs: 8
  checkpoint_freq: 10000
