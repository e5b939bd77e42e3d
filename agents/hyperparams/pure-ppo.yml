# Pure RL (base "none": the action is the whole command) with PPO over 256 native envs and a 5 ms low-pass on
# the command (the smoothing that kept pure PPO free of limit cycles in results/agents/ablations/residual.md,
# variant pure-ppo-lp5). One seed in five of this setting chattered at the end of its run (42 % of the
# training scenarios; the price c_du = 0.02 did not cure it, ablations/round3-pure.md), so the zip holds the
# evaluated policy with the fewest limit cycles, then the lowest error, on the run's own evaluation scenarios
# (select: best, every 250k decisions; training distribution, never a suite).
# Pure RL is `ehss-gym train --base none`, which also sets the residual's scale to 1; rl_zoo3 has no --base, so
# there the file trains a residual over the env's default base unless env_kwargs.residual says base: none, scale: 1.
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
    residual: {decision_rate: 1000, tau: 0.005}

# ehss-gym train's own settings (agents/train.py); rl_zoo3 reads the env's entry alone
ehss_gym:
  eval_envs: 16
  checkpoint_freq: 250000
  select: best
