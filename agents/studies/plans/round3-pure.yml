# Round 3 (issue 11): pure PPO (base none; the plan's base is scored alone for comparison) with the 5 ms low-pass of agents/hyperparams/pure-ppo.yml and the
# residual's command-change price c_du 0.02 added: in round 2 one of the five pure-PPO seeds (s2) chattered on
# 42 % of these training scenarios. Every seed, scored on 64 training scenarios of EHSS-Realistic-v0:
#   ehss-gym study ablation agents/studies/plans/round3-pure.yml --out results/agents/ablations/round3-pure
env_id: ehss_gym/EHSS-Realistic-v0
base: eso-arise-tuned-realistic
timesteps: 1000000
seeds: [0, 1, 2, 3, 4]
scenarios: 64
scenario_seed: 3000017
variants:
  pure-ppo-lp5-du02: {algo: ppo, base: none, hyperparams: pure-ppo.yml, set: {ehss_gym.residual.c_du: 0.02}}
