# Round 8 (issue 11): the chatter guard (hf_guard 0.02: the residual fades out as the command's running RMS
# above 10 Hz rises from hf0 = 0.01 to the evaluator's limit-cycle threshold, 0.02) on the two residuals of the
# committed realistic groups, whose error gains came with more limit cycles than their base's: 250 Hz through
# a 10 ms low-pass with no price (residual-ppo-250hz.yml), and 1 kHz with c_du 0.02 (residual-ppo.yml), both
# selected on their own evaluation scenarios, over 3M decisions each. Scored on 64 training scenarios of EHSS-Realistic-v0 (not a suite):
#   ehss-gym study ablation agents/studies/plans/round8-realistic-guard.yml --out results/agents/ablations/round8-realistic-guard
env_id: ehss_gym/EHSS-Realistic-v0
base: eso-arise-tuned-realistic
timesteps: 3000000
seeds: [0]
scenarios: 64
scenario_seed: 3000017
variants:
  ppo-250hz-guard:
    algo: ppo
    hyperparams: residual-ppo-250hz.yml
    set: {ehss_gym.residual.hf_guard: 0.02}
  ppo-1khz-du02-guard:
    algo: ppo
    hyperparams: residual-ppo.yml
    set: {ehss_gym.residual.hf_guard: 0.02, ehss_gym.checkpoint_freq: 250000, ehss_gym.select: best}
