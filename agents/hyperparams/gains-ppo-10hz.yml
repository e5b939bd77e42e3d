# PPO on the gain-scheduling task at 10 decisions/s (the decision-rate study of agents/studies/gain_schedule.py), in
# rl-baselines3-zoo's format (see agents/train.py for the ehss_gym keys). 256 native envs; the budget is 10M
# plant steps (`n_timesteps` decisions of 1000/10 plant steps); gamma gives a 1 s horizon.
ehss_gym/EHSS-GainSchedule-v0:
  n_timesteps: 100000
  n_envs: 256
  policy: MlpPolicy
  n_steps: 16
  batch_size: 1024
  n_epochs: 5
  learning_rate: 3.0e-4
  gamma: 0.9
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs:
    net_arch: [64, 64]
    log_std_init: -2.0
  env_kwargs:
    gains: {decision_rate: 10}

# ehss-gym train's own settings (agents/train.py); rl_zoo3 reads the env's entry alone
ehss_gym:
  eval_envs: 32
  checkpoint_freq: 25000
