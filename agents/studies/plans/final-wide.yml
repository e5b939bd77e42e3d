# The 250 Hz residual group on eso-arise-tpe-wide trained by agents/sweeps/main.yml, scored on 64 training
# scenarios of EHSS-v0 (not a suite), every seed:
#   ehss-gym study ablation agents/studies/plans/final-wide.yml --out results/agents/ablations/final-wide
env_id: ehss_gym/EHSS-v0
base: eso-arise-tpe-wide
timesteps: 3000000
seeds: [0, 1, 2, 3, 4]
scenarios: 64
scenario_seed: 3000017
variants:
  residual-ppo-250hz-wide: {algo: ppo, runs: results/agents/runs/residual-ppo-250hz-wide}
