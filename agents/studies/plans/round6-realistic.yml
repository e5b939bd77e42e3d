# Round 6 (issue 11): the 250 Hz residual on eso-arise-tuned-realistic chattered as its training went on
# (round 5; the committed group keeps early policies, 14 % limit cycles on the suite against the rival's 12 %),
# and c_du 0.02 removed its gain; a small price between. Scored on 64 training scenarios (not a suite):
#   ehss-gym study ablation agents/studies/plans/round6-realistic.yml --out results/agents/ablations/round6-realistic
env_id: ehss_gym/EHSS-Realistic-v0
base: eso-arise-tuned-realistic
timesteps: 3000000
seeds: [0]
scenarios: 64
scenario_seed: 3000017
variants:
  ppo-250hz-lp10-du005: {algo: ppo, hyperparams: residual-ppo-250hz.yml, set: {ehss_gym.residual.c_du: 0.005}}
