# PPO over many native envs (agents.sb3.vecenv): 256 envs share one batched plant step and one batched base
# controller, so a rollout of 256 x 64 decisions costs little more than 64 single steps; 5 epochs of
# minibatches of 2048 per rollout (40 gradient steps). A residual with a 5 ms low-pass, its state in the observation.
ehss_gym/EHSS-Residual-v0:
  n_timesteps: 2000000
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
    residual: {scale: 0.1, decision_rate: 1000, tau: 0.005}

# ehss-gym train's own settings (agents/train.py); rl_zoo3 reads the env's entry alone
ehss_gym:
  eval_envs: 16
  checkpoint_freq: 500000
