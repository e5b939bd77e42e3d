# Twin Delayed DDPG on the residual task, in rl-baselines3-zoo's format (see agents/train.py for the
# ehss_gym keys).
ehss_gym/EHSS-Residual-v0:
  n_timesteps: 100000
  n_envs: 4
  policy: MlpPolicy
  learning_rate: 1.0e-3
  buffer_size: 300000
  batch_size: 256
  learning_starts: 0
  gamma: 0.995           # a 0.2 s horizon at 1000 decisions/s
  tau: 0.005
  train_freq: 1
  gradient_steps: 1
  policy_delay: 2
  target_policy_noise: 0.05
  target_noise_clip: 0.1
  policy_kwargs:
    net_arch: [64, 64]
  env_kwargs:
    residual: {scale: 0.1, decision_rate: 1000}
  noise_type: normal
  noise_std: 0.05

# ehss-gym train's own settings (agents/train.py); rl_zoo3 reads the env's entry alone
ehss_gym:
  warm_start: 10000
  critic_burn_in: 2000
  eval_envs: 8
  checkpoint_freq: 10000
