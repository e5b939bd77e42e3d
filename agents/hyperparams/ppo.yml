# Proximal Policy Optimisation on the residual task, in rl-baselines3-zoo's format (see agents/train.py for
# the ehss_gym keys; warm start and burn-in are for off-policy algorithms and do not apply).
ehss_gym/EHSS-Residual-v0:
  n_timesteps: 200000
  n_envs: 8
  policy: MlpPolicy
  n_steps: 256
  batch_size: 256
  n_epochs: 5
  learning_rate: 3.0e-4
  gamma: 0.995           # a 0.2 s horizon at 1000 decisions/s
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs:
    net_arch: [64, 64]
    log_std_init: -2.0
  env_kwargs:
    residual: {scale: 0.1, decision_rate: 1000}

# ehss-gym train's own settings (agents/train.py); rl_zoo3 reads the env's entry alone
ehss_gym:
  eval_envs: 8
  checkpoint_freq: 20000
