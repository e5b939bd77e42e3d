# Round 5 (issue 11): on EHSS-v0 the residual on eso-arise-tpe-wide without the command-change price gained error
# and chattered (round 4: 0.62x the base's IQM, 20 % limit cycles; c_du 0.005: 0.83x, 9 %). Two ways between:
# a smaller price, and slower decisions (250 Hz) through a 10 ms low-pass (smooth on realistic in round 1).
# Rule fixed before the runs: a wide group is trained only from a variant whose limit-cycle rate on these
# training scenarios is at most the base's + 2 points, the lowest IQM among those. Scored on 64 training
# scenarios of EHSS-v0 (not a suite):
#   ehss-gym study ablation agents/studies/plans/round5-wide.yml --out results/agents/ablations/round5-wide
env_id: ehss_gym/EHSS-v0
base: eso-arise-tpe-wide
timesteps: 3000000
seeds: [0]
scenarios: 64
scenario_seed: 3000017
variants:
  ppo-du002-lin:       {algo: ppo, hyperparams: residual-ppo.yml, set: {learning_rate: lin_3e-4, ehss_gym.residual.c_du: 0.002}}
  ppo-250hz-lp10-lin:  {algo: ppo, hyperparams: residual-ppo.yml, set: {learning_rate: lin_3e-4, ehss_gym.residual.c_du: 0.0, ehss_gym.residual.decision_rate: 250, ehss_gym.residual.tau: 0.01, gamma: 0.98}}
