# The residual PPO of the final groups, picked on training scenarios (results/agents/ablations/residual-1m.md,
# variant ppo-du02): PPO over 256 native envs, no filter, the command's change per plant step priced at
# c_du = 0.02 per (0.01)^2; the best balance of error, limit cycles and smoothness among the variants measured
# (the low-pass alone kept the chatter, the rate limit made it worse, stronger c_du or a low-pass with it gave
# up the error).
ehss_gym/EHSS-Residual-v0:
  n_timesteps: 1000000
  n_envs: 256
  policy: MlpPolicy
  n_steps: 64
  batch_size: 2048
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
    residual: {scale: 0.1, decision_rate: 1000, c_du: 0.02}

# ehss-gym train's own settings (agents/train.py); rl_zoo3 reads the env's entry alone
ehss_gym:
  eval_envs: 16
  checkpoint_freq: 500000
