# The smoothing ablation of the residual on the realistic training distribution (agents.studies.ablation):
#   ehss-gym study ablation agents/studies/plans/residual.yml --out results/agents/ablations/residual
# Every variant: the same base, seeds, decisions and scored scenarios; only the keys under `set` differ from
# the many-env hyperparameter files (PPO: 256 envs; SAC: 128 envs per gradient step).
env_id: ehss_gym/EHSS-Realistic-v0
base: eso-arise-tuned-realistic
timesteps: 500000
seeds: [0]
scenarios: 64
scenario_seed: 3000017
variants:
  ppo-raw:        {algo: ppo, hyperparams: ppo-many.yml, set: {ehss_gym.residual.tau: 0.0}}
  ppo-lp5:        {algo: ppo, hyperparams: ppo-many.yml, set: {ehss_gym.residual.tau: 0.005}}
  ppo-lp20:       {algo: ppo, hyperparams: ppo-many.yml, set: {ehss_gym.residual.tau: 0.02}}
  ppo-rate2:      {algo: ppo, hyperparams: ppo-many.yml, set: {ehss_gym.residual.tau: 0.0, ehss_gym.residual.rate_limit: 2.0}}
  ppo-du:         {algo: ppo, hyperparams: ppo-many.yml, set: {ehss_gym.residual.tau: 0.0, ehss_gym.residual.c_du: 0.1}}
  ppo-lp5-e0:     {algo: ppo, hyperparams: ppo-many.yml, set: {ehss_gym.residual.tau: 0.005, ehss_gym.residual.e0: 1.0e-5}}
  sac-lp5:        {algo: sac, hyperparams: sac-many.yml, set: {ehss_gym.residual.tau: 0.005}}
  sac-lp5-caps:   {algo: sac, hyperparams: sac-many.yml, set: {ehss_gym.residual.tau: 0.005, ehss_gym.caps: {lambda_t: 1.0, lambda_s: 1.0, sigma: 0.1}}}
  pure-ppo-lp5:   {algo: ppo, hyperparams: ppo-many.yml, base: none, set: {ehss_gym.residual.tau: 0.005}}
  ppo-du02:       {algo: ppo, hyperparams: ppo-many.yml, set: {ehss_gym.residual.tau: 0.0, ehss_gym.residual.c_du: 0.02}}
  ppo-e0:         {algo: ppo, hyperparams: ppo-many.yml, set: {ehss_gym.residual.tau: 0.0, ehss_gym.residual.e0: 1.0e-5}}
  ppo-e0-du02:    {algo: ppo, hyperparams: ppo-many.yml, set: {ehss_gym.residual.tau: 0.0, ehss_gym.residual.e0: 1.0e-5, ehss_gym.residual.c_du: 0.02}}
  ppo-dr250-lp10: {algo: ppo, hyperparams: ppo-many.yml, set: {ehss_gym.residual.tau: 0.01, ehss_gym.residual.decision_rate: 250}}
  pure-sac-lp5:   {algo: sac, hyperparams: sac-many.yml, base: none, set: {ehss_gym.residual.tau: 0.005}}
