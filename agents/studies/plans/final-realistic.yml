# The final groups trained by agents/sweeps/main.yml, scored on the ablation's 64 training scenarios of
# EHSS-Realistic-v0 (not a suite), every seed:
#   ehss-gym study ablation agents/studies/plans/final-realistic.yml --out results/agents/ablations/final-realistic
env_id: ehss_gym/EHSS-Realistic-v0
base: eso-arise-tuned-realistic
timesteps: 1000000
seeds: [0, 1, 2, 3, 4]
scenarios: 64
scenario_seed: 3000017
variants:
  residual-ppo-realistic: {algo: ppo, runs: results/agents/runs/residual-ppo-realistic}
  pure-ppo-realistic:     {algo: ppo, runs: results/agents/runs/pure-ppo-realistic, base: none}
