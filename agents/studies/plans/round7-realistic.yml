# Round 7 (issue 11): the 250 Hz residual on eso-arise-tuned-realistic gained error but chattered as training went
# on (round 5); slower still: 100 Hz decisions through a 20 ms low-pass (1M decisions, the plant steps of 2.5M at
# 250 Hz; gamma 0.95 keeps the 0.2 s horizon), and 250 Hz through 20 ms. Scored on 64 training scenarios (not a suite):
#   ehss-gym study ablation agents/studies/plans/round7-realistic.yml --out results/agents/ablations/round7-realistic
env_id: ehss_gym/EHSS-Realistic-v0
base: eso-arise-tuned-realistic
timesteps: 1000000
seeds: [0]
scenarios: 64
scenario_seed: 3000017
variants:
  ppo-100hz-lp20: {algo: ppo, hyperparams: residual-ppo-250hz.yml, set: {ehss_gym.residual.decision_rate: 100, ehss_gym.residual.tau: 0.02, gamma: 0.95, ehss_gym.checkpoint_freq: 200000}}
  ppo-250hz-lp20: {algo: ppo, hyperparams: residual-ppo-250hz.yml, set: {ehss_gym.residual.tau: 0.02, ehss_gym.checkpoint_freq: 200000}}
