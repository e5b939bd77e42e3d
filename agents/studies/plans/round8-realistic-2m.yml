# Round 8 (issue 11): the best 1M-decision variant of round8-realistic-1khz.yml (1 kHz, c_hf 0.2, e0 = 10 um)
# over 2M decisions with the learning rate decaying linearly to 0 (longer 1 kHz runs at a constant rate
# diverged in round 4). Scored on 64 training scenarios of EHSS-Realistic-v0 (not a suite):
#   ehss-gym study ablation agents/studies/plans/round8-realistic-2m.yml --out results/agents/ablations/round8-realistic-2m
env_id: ehss_gym/EHSS-Realistic-v0
base: eso-arise-tuned-realistic
timesteps: 2000000
seeds: [0]
scenarios: 64
scenario_seed: 3000017
variants:
  ppo-1khz-hf02-e10-lin:
    algo: ppo
    hyperparams: residual-ppo.yml
    set: {ehss_gym.residual.c_du: 0.0, ehss_gym.residual.c_hf: 0.2, ehss_gym.residual.e0: 1.0e-5,
          learning_rate: lin_3e-4, ehss_gym.checkpoint_freq: 250000, ehss_gym.select: best}
