# Round 9 (issue 11): the high-frequency hinge of residual-ppo-hf.yml (c_hf 0.2 beyond hf0 0.01, e0 10 um) capped
# and made a constraint. Uncapped, the hinge of a saturated limit cycle costs c_hf x ~2400 per step, so that the
# 5 % of training scenarios where the base itself chatters dominate the rewards' spread (the base alone: mean
# uncapped hinge ~390 per step, capped at 1 ~0.06). hf-cap: the same price capped at one hinge unit per step
# (a step at 2 hf0). hf-cap-lagrange: c_hf as a Lagrange multiplier that holds the rollouts' mean capped hinge to
# 0.25 (exploration noise alone, log_std -2 at scale 0.1, puts about 0.19 on every step; the base's own cycles
# about 0.06). Seeds 0 and 1: the hf group learned on seed 0, not on 1. Scored on 64 training scenarios of
# EHSS-Realistic-v0 (not a suite):
#   ehss-gym study ablation agents/studies/plans/round9-realistic-lagrange.yml --out results/agents/ablations/round9-realistic-lagrange
env_id: ehss_gym/EHSS-Realistic-v0
base: eso-arise-tuned-realistic
timesteps: 1000000
seeds: [0, 1]
scenarios: 64
scenario_seed: 3000017
variants:
  hf-cap: {algo: ppo, hyperparams: residual-ppo-hf.yml, set: {ehss_gym.residual.hf_cap: 1.0}}
  hf-cap-lagrange:
    algo: ppo
    hyperparams: residual-ppo-hf.yml
    set: {ehss_gym.residual.hf_cap: 1.0, ehss_gym.lagrange: {budget: 0.25, lr: 5.0}}
