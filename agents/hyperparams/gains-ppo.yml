# PPO on the gain-scheduling task: the final groups of agents/sweeps/main.yml (5 seeds per training distribution).
# The settings of the decision-rate study's 200 Hz run (gains-ppo-200hz.yml), chosen on the training seeds: it tied
# with 50 Hz at the end of its budget and makes a decision 4x cheaper (1M decisions = 5M plant steps), in
# rl-baselines3-zoo's format (see agents/train.py for the ehss_gym keys). 256 native envs; 1M decisions per seed;
# gamma gives a 1 s horizon.
ehss_gym/EHSS-GainSchedule-v0:
  n_timesteps: 1000000
  n_envs: 256
  policy: MlpPolicy
  n_steps: 64
  batch_size: 4096
  n_epochs: 5
  learning_rate: 3.0e-4
  gamma: 0.995
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs:
    net_arch: [64, 64]
    log_std_init: -2.0
  env_kwargs:
    gains: {decision_rate: 200}

# ehss-gym train's own settings (agents/train.py); rl_zoo3 reads the env's entry alone
ehss_gym:
  eval_envs: 32
  checkpoint_freq: 250000
