# Round 4 (issue 11): round 3's residual on the TPE rival eso-arise-tpe-wide gave up error for a smoother command (the
# price c_du = 0.02 also falls on the base's own command changes, which this base makes large); the same
# residual with a lower price or none, with the learning rate decaying linearly to 0. Scored on 64 training
# scenarios of EHSS-v0 (not a suite):
#   ehss-gym study ablation agents/studies/plans/round4-wide.yml --out results/agents/ablations/round4-wide
env_id: ehss_gym/EHSS-v0
base: eso-arise-tpe-wide
timesteps: 3000000
seeds: [0]
scenarios: 64
scenario_seed: 3000017
variants:
  ppo-du0-lin:     {algo: ppo, hyperparams: residual-ppo.yml, set: {learning_rate: lin_3e-4, ehss_gym.residual.c_du: 0.0}}
  ppo-du005-lin:   {algo: ppo, hyperparams: residual-ppo.yml, set: {learning_rate: lin_3e-4, ehss_gym.residual.c_du: 0.005}}
