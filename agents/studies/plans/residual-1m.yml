# Round 2 of the residual ablation (agents.studies.ablation): the smooth candidates of agents/studies/plans/residual.yml at
# the final groups' budget of 1M decisions:
#   ehss-gym study ablation agents/studies/plans/residual-1m.yml --out results/agents/ablations/residual-1m
env_id: ehss_gym/EHSS-Realistic-v0
base: eso-arise-tuned-realistic
timesteps: 1000000
seeds: [0]
scenarios: 64
scenario_seed: 3000017
variants:
  ppo-du02:       {algo: ppo, hyperparams: ppo-many.yml, set: {ehss_gym.residual.tau: 0.0, ehss_gym.residual.c_du: 0.02}}
  ppo-du05:       {algo: ppo, hyperparams: ppo-many.yml, set: {ehss_gym.residual.tau: 0.0, ehss_gym.residual.c_du: 0.05}}
  ppo-e0-du01:    {algo: ppo, hyperparams: ppo-many.yml, set: {ehss_gym.residual.tau: 0.0, ehss_gym.residual.e0: 1.0e-5, ehss_gym.residual.c_du: 0.01}}
  ppo-lp5-du02:   {algo: ppo, hyperparams: ppo-many.yml, set: {ehss_gym.residual.tau: 0.005, ehss_gym.residual.c_du: 0.02}}
