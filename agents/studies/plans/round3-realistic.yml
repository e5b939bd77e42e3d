# Round 3 (issue 11): the realistic residual at 3M decisions, with the default error scale and with e0 = 10 um
# (half the observation's jitter under sensor noise, round 1), both with c_du 0.02; and pure PPO with the
# command-change price added to its 5 ms low-pass (one of the five pure-PPO seeds of round 2 chattered).
# Scored on 64 training scenarios of EHSS-Realistic-v0 (not a suite):
#   ehss-gym study ablation agents/studies/plans/round3-realistic.yml --out results/agents/ablations/round3-realistic
env_id: ehss_gym/EHSS-Realistic-v0
base: eso-arise-tuned-realistic
timesteps: 3000000
seeds: [0]
scenarios: 64
scenario_seed: 3000017
variants:
  ppo-du02-3m:    {algo: ppo, hyperparams: residual-ppo.yml}
  ppo-e0-du02-3m: {algo: ppo, hyperparams: residual-ppo.yml, set: {ehss_gym.residual.e0: 1.0e-5}}
