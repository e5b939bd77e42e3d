# The residual PPO of round 5 (results/agents/ablations/round5-wide.md, variant ppo-250hz-lp10-lin), picked on
# training scenarios of EHSS-v0: decisions at 250 Hz through a 10 ms low-pass on the residual, no price on the
# command's change, the learning rate decaying linearly to 0 over 3M decisions. At 1 kHz the residual answered
# sensor noise and the loop chattered unless c_du priced it, which cost the error gain (rounds 1-4); slower,
# filtered decisions leave the residual the low-frequency part of the correction, where the gain was.
# The zip holds the evaluated policy with the fewest limit cycles, then the lowest error, on the run's own
# evaluation scenarios (select: best; training distribution, never a suite).
ehss_gym/EHSS-Residual-v0:
  n_timesteps: 3000000
  n_envs: 256
  policy: MlpPolicy
  n_steps: 64
  batch_size: 2048
  n_epochs: 5
  learning_rate: lin_3e-4
  gamma: 0.98            # the 0.2 s horizon of gamma 0.995 at 1000 decisions/s, at 250 decisions/s
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs:
    net_arch: [64, 64]
    log_std_init: -2.0
  env_kwargs:
    residual: {scale: 0.1, decision_rate: 250, tau: 0.01}

# ehss-gym train's own settings (agents/train.py); rl_zoo3 reads the env's entry alone
ehss_gym:
  eval_envs: 16
  checkpoint_freq: 500000
  select: best
