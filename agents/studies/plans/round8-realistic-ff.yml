# Round 8 (issue 11): a feedforward residual (observation: feedforward, without the error, the position, the
# base's command and the observer's tracking state), whose only way back from the plant is the observer's
# disturbance estimate and the adaptation: the friction and the dead zone of the realistic plants act at the
# reference's reversals, which a feedforward can foresee from the reference. Scored on 64 training scenarios of
# EHSS-Realistic-v0 (not a suite):
#   ehss-gym study ablation agents/studies/plans/round8-realistic-ff.yml --out results/agents/ablations/round8-realistic-ff
env_id: ehss_gym/EHSS-Realistic-v0
base: eso-arise-tuned-realistic
timesteps: 3000000
seeds: [0]
scenarios: 64
scenario_seed: 3000017
variants:
  ppo-250hz-ff:
    algo: ppo
    hyperparams: residual-ppo-250hz.yml
    set: {ehss_gym.residual.observation: feedforward}
  ppo-1khz-ff:
    algo: ppo
    hyperparams: residual-ppo.yml
    set: {ehss_gym.residual.c_du: 0.0, ehss_gym.residual.observation: feedforward, learning_rate: lin_3e-4,
          ehss_gym.checkpoint_freq: 500000, ehss_gym.select: best}
