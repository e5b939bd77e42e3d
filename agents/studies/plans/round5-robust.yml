# Round 5 (issue 11): the residual that won on EHSS-v0 in round 5 (agents/hyperparams/residual-ppo-250hz.yml:
# 250 Hz decisions through a 10 ms low-pass, no command-change price, linear learning-rate decay, 3M decisions)
# on EHSS-Robust-v0's rival eso-arise-tpe. Scored on 64 training scenarios of EHSS-Robust-v0 (not a suite):
#   ehss-gym study ablation agents/studies/plans/round5-robust.yml --out results/agents/ablations/round5-robust
env_id: ehss_gym/EHSS-Robust-v0
base: eso-arise-tpe
timesteps: 3000000
seeds: [0]
scenarios: 64
scenario_seed: 3000017
variants:
  ppo-250hz-lp10-lin: {algo: ppo, hyperparams: residual-ppo-250hz.yml}
