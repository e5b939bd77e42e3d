# Round 7 (issue 11), the 250 Hz residual through a 20 ms low-pass of round7-realistic.yml at the groups' 3M
# decisions. Scored on 64 training scenarios of EHSS-Realistic-v0 (not a suite):
#   ehss-gym study ablation agents/studies/plans/round7-realistic-3m.yml --out results/agents/ablations/round7-realistic-3m
env_id: ehss_gym/EHSS-Realistic-v0
base: eso-arise-tuned-realistic
timesteps: 3000000
seeds: [0]
scenarios: 64
scenario_seed: 3000017
variants:
  ppo-250hz-lp20-3m: {algo: ppo, hyperparams: residual-ppo-250hz.yml, set: {ehss_gym.residual.tau: 0.02}}
