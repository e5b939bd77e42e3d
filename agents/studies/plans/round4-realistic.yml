# Round 4 (issue 11): round 3's 3M-decision residual diverged after 2M decisions at a constant learning rate
# (evaluation IQM 151 -> 189 -> 1823 um); the same with the RL Zoo's linear decay to 0, at two initial rates.
# Scored on 64 training scenarios of EHSS-Realistic-v0 (not a suite):
#   ehss-gym study ablation agents/studies/plans/round4-realistic.yml --out results/agents/ablations/round4-realistic
env_id: ehss_gym/EHSS-Realistic-v0
base: eso-arise-tuned-realistic
timesteps: 3000000
seeds: [0]
scenarios: 64
scenario_seed: 3000017
variants:
  ppo-du02-lin3e-4: {algo: ppo, hyperparams: residual-ppo.yml, set: {learning_rate: lin_3e-4}}
  ppo-du02-lin1e-4: {algo: ppo, hyperparams: residual-ppo.yml, set: {learning_rate: lin_1e-4}}
