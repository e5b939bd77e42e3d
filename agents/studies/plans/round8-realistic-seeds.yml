# Round 8 (issue 11): the 1 kHz high-frequency-priced residual (agents/hyperparams/residual-ppo-hf.yml) learned
# on seeds 0 and 3 of its group and stayed near its base on seeds 1, 2 and 4 (their evaluations.json). On two
# of the seeds where it did not learn: wider initial exploration, or a hinge that starts higher (hf0 0.015),
# so that exploration noise alone costs less. Scored on 64 training scenarios of EHSS-Realistic-v0 (not a
# suite):
#   ehss-gym study ablation agents/studies/plans/round8-realistic-seeds.yml --out results/agents/ablations/round8-realistic-seeds
env_id: ehss_gym/EHSS-Realistic-v0
base: eso-arise-tuned-realistic
timesteps: 1000000
seeds: [1, 2]
scenarios: 64
scenario_seed: 3000017
variants:
  hf-std15: {algo: ppo, hyperparams: residual-ppo-hf.yml, set: {policy_kwargs.log_std_init: -1.5}}
  hf-h015: {algo: ppo, hyperparams: residual-ppo-hf.yml, set: {ehss_gym.residual.hf0: 0.015}}
