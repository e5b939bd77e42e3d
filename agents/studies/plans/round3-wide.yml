# Round 3 (issue 11): the residual of the final groups (agents/hyperparams/residual-ppo.yml, c_du 0.02) on top
# of the TPE rival of EHSS-v0, at 3M decisions, scored on 64 training scenarios of EHSS-v0 (not a suite):
#   ehss-gym study ablation agents/studies/plans/round3-wide.yml --out results/agents/ablations/round3-wide
env_id: ehss_gym/EHSS-v0
base: eso-arise-tpe-wide
timesteps: 3000000
seeds: [0]
scenarios: 64
scenario_seed: 3000017
variants:
  ppo-du02-tpe: {algo: ppo, hyperparams: residual-ppo.yml}
