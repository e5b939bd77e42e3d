# The pure-PPO group trained by agents/sweeps/main.yml (agents/hyperparams/pure-ppo.yml: 5 ms low-pass, the
# policy selected on the run's own evaluation scenarios), scored on 64 training scenarios of
# EHSS-Realistic-v0 (not a suite), every seed:
#   ehss-gym study ablation agents/studies/plans/final-pure.yml --out results/agents/ablations/final-pure
env_id: ehss_gym/EHSS-Realistic-v0
base: eso-arise-tuned-realistic
timesteps: 1000000
seeds: [0, 1, 2, 3, 4]
scenarios: 64
scenario_seed: 3000017
variants:
  pure-ppo-realistic: {algo: ppo, base: none, runs: results/agents/runs/pure-ppo-realistic}
