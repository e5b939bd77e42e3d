# Round 8 (issue 11), at 1 kHz decisions: round 1's unpriced residual learned 0.55x its base's error and
# chattered (84 % limit cycles); here the price falls on the command's running RMS above 10 Hz beyond
# hf0 = 0.01 (c_hf) instead of on every change of the command (c_du). Scored on 64 training scenarios of
# EHSS-Realistic-v0 (not a suite):
#   ehss-gym study ablation agents/studies/plans/round8-realistic-1khz.yml --out results/agents/ablations/round8-realistic-1khz
env_id: ehss_gym/EHSS-Realistic-v0
base: eso-arise-tuned-realistic
timesteps: 1000000
seeds: [0]
scenarios: 64
scenario_seed: 3000017
variants:
  ppo-1khz-hf1:
    algo: ppo
    hyperparams: residual-ppo.yml
    set: {ehss_gym.residual.c_du: 0.0, ehss_gym.residual.c_hf: 1.0, ehss_gym.checkpoint_freq: 250000,
          ehss_gym.select: best}
  ppo-1khz-hf02:
    algo: ppo
    hyperparams: residual-ppo.yml
    set: {ehss_gym.residual.c_du: 0.0, ehss_gym.residual.c_hf: 0.2, ehss_gym.checkpoint_freq: 250000,
          ehss_gym.select: best}
  ppo-1khz-hf02-e10:
    algo: ppo
    hyperparams: residual-ppo.yml
    set: {ehss_gym.residual.c_du: 0.0, ehss_gym.residual.c_hf: 0.2, ehss_gym.residual.e0: 1.0e-5,
          ehss_gym.checkpoint_freq: 250000, ehss_gym.select: best}
  ppo-1khz-hf02-e10-h005:
    algo: ppo
    hyperparams: residual-ppo.yml
    set: {ehss_gym.residual.c_du: 0.0, ehss_gym.residual.c_hf: 0.2, ehss_gym.residual.e0: 1.0e-5,
          ehss_gym.residual.hf0: 0.005, ehss_gym.checkpoint_freq: 250000, ehss_gym.select: best}
  ppo-1khz-hf05-e10:
    algo: ppo
    hyperparams: residual-ppo.yml
    set: {ehss_gym.residual.c_du: 0.0, ehss_gym.residual.c_hf: 0.5, ehss_gym.residual.e0: 1.0e-5,
          ehss_gym.checkpoint_freq: 250000, ehss_gym.select: best}
  ppo-1khz-hf02-e10-std3:
    algo: ppo
    hyperparams: residual-ppo.yml
    set: {ehss_gym.residual.c_du: 0.0, ehss_gym.residual.c_hf: 0.2, ehss_gym.residual.e0: 1.0e-5,
          policy_kwargs.log_std_init: -3.0, ehss_gym.checkpoint_freq: 250000, ehss_gym.select: best}
  ppo-1khz-hf1-h012-e10:
    algo: ppo
    hyperparams: residual-ppo.yml
    set: {ehss_gym.residual.c_du: 0.0, ehss_gym.residual.c_hf: 1.0, ehss_gym.residual.hf0: 0.012,
          ehss_gym.residual.e0: 1.0e-5, ehss_gym.checkpoint_freq: 250000, ehss_gym.select: best}
  ppo-1khz-hf02-e10-guard:
    algo: ppo
    hyperparams: residual-ppo.yml
    set: {ehss_gym.residual.c_du: 0.0, ehss_gym.residual.c_hf: 0.2, ehss_gym.residual.e0: 1.0e-5,
          ehss_gym.residual.hf_guard: 0.02, ehss_gym.checkpoint_freq: 250000, ehss_gym.select: best}
