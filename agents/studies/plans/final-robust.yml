# The robust group trained by agents/sweeps/main.yml, scored on 64 training scenarios of EHSS-Robust-v0
# (not a suite), every seed:
#   ehss-gym study ablation agents/studies/plans/final-robust.yml --out results/agents/ablations/final-robust
env_id: ehss_gym/EHSS-Robust-v0
base: eso-arise-tuned
timesteps: 1000000
seeds: [0, 1, 2, 3, 4]
scenarios: 64
scenario_seed: 3000017
variants:
  residual-ppo-robust: {algo: ppo, runs: results/agents/runs/residual-ppo-robust}
