# Round 8 (issue 11): the 250 Hz residual of residual-ppo-250hz.yml with a price on the command's running RMS
# above 10 Hz beyond hf0 = 0.01 (c_hf; the evaluator's limit-cycle flag is at 0.02), which costs a calm loop
# nothing, where c_du priced every change of the command. Round 5's run of this residual chattered late in
# training while its error kept falling. Scored on 64 training scenarios of EHSS-Realistic-v0 (not a suite):
#   ehss-gym study ablation agents/studies/plans/round8-realistic.yml --out results/agents/ablations/round8-realistic
env_id: ehss_gym/EHSS-Realistic-v0
base: eso-arise-tuned-realistic
timesteps: 3000000
seeds: [0]
scenarios: 64
scenario_seed: 3000017
variants:
  ppo-250hz-hf1: {algo: ppo, hyperparams: residual-ppo-250hz.yml, set: {ehss_gym.residual.c_hf: 1.0}}
  ppo-250hz-hf02-e10:
    algo: ppo
    hyperparams: residual-ppo-250hz.yml
    set: {ehss_gym.residual.c_hf: 0.2, ehss_gym.residual.e0: 1.0e-5}
  ppo-250hz-hf005:
    algo: ppo
    hyperparams: residual-ppo-250hz.yml
    set: {ehss_gym.residual.c_hf: 0.05}
