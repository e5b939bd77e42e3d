# Soft Actor-Critic with many native envs per gradient step (agents.sb3.vecenv): 128 envs step together and
# every vector step (128 decisions) is followed by one gradient step on a batch of 256, so the learner no longer
# sets the pace of the envs (the committed sac.yml: 4 envs, one update per decision).
ehss_gym/EHSS-Residual-v0:
  n_timesteps: 1000000
  n_envs: 128
  policy: MlpPolicy
  learning_rate: 3.0e-4
  buffer_size: 1000000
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
    residual: {scale: 0.1, decision_rate: 1000, tau: 0.005}

# ehss-gym train's own settings (agents/train.py); rl_zoo3 reads the env's entry alone
ehss_gym:
  initial_log_std: -3.0
  warm_start: 25600
  critic_burn_in: 1000
  eval_envs: 16
  checkpoint_freq: 500000
