# The residual PPO of round 8 (results/agents/ablations/round8-realistic-1khz.md, variant ppo-1khz-hf02-e10),
# picked on training scenarios of EHSS-Realistic-v0: decisions at 1 kHz, no price on the command's change
# (c_du), but a price c_hf = 0.2 on the command's running RMS above 10 Hz beyond hf0 = 0.01 (the evaluator flags
# a limit cycle at 0.02), and the error observed on the scale e0 = 10 um. Round 1's unpriced residual learned
# 0.55x its base's error and chattered on 84 % of the scenarios; c_du bought the smoothness with most of the
# gain, because it prices every change of the command; the hinge prices only a loop that starts to oscillate.
# Stronger hinges (c_hf 0.5, 1; hf0 0.005) or less exploration (log_std -3) learned little in 1M decisions;
# 2M decisions with a decaying learning rate (round8-realistic-2m.md) chattered on more of its evaluation
# scenarios as training went on (up to 31 %) and ended at 117 um with 6 %. The zip holds the evaluated
# policy with the fewest limit cycles, then the lowest error, on the run's own evaluation scenarios (select:
# best; training distribution, never a suite).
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
    residual: {scale: 0.1, decision_rate: 1000, e0: 1.0e-5, c_hf: 0.2}

# ehss-gym train's own settings (agents/train.py); rl_zoo3 reads the env's entry alone
ehss_gym:
  eval_envs: 16
  checkpoint_freq: 250000
  select: best
