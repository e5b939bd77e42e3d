# The residual PPO of round 8 (results/agents/ablations/round8-realistic-guard.md, variant ppo-1khz-du02-guard),
# picked on training scenarios of EHSS-Realistic-v0: the committed 1 kHz residual (residual-ppo.yml: the
# command's change priced at c_du 0.02) with the chatter guard: the residual's authority fades from 1 to 0 as
# the command's running RMS above 10 Hz rises from hf0 = 0.01 to hf_guard = 0.02 (the evaluator's limit-cycle
# threshold), so that the valve is handed back to the base when the loop starts to oscillate. Its evaluations
# peaked early (250k decisions) and the later ones fell back towards the base: the zip holds the evaluated
# policy with the fewest limit cycles, then the lowest error, on the run's own evaluation scenarios, every 250k
# decisions (select: best; training distribution, never a suite).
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
    residual: {scale: 0.1, decision_rate: 1000, c_du: 0.02, hf_guard: 0.02}

# ehss-gym train's own settings (agents/train.py); rl_zoo3 reads the env's entry alone
ehss_gym:
  eval_envs: 16
  checkpoint_freq: 250000
  select: best
