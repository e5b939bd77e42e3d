# Round 12 (issue 11): the 250 Hz residual on a dithered base. A fixed dither on the realistic rival's command
# (results/agents/ablations/dither-realistic.md, `ehss-gym study dither`) buys what the residuals bought without
# chattering: at 250 Hz, amplitude 0.015 (0.15 V) gives 138 um at the base's 5 % limit cycles, paired ratio 0.81,
# and 0.01 (0.1 V) 146 um, 0.90, the gain larger where the valve's dead zone is; the chattering residuals of
# rounds 5-11 reached their lowest errors by making the command oscillate, a dither of their own. Here the
# residual of residual-ppo-250hz.yml learns on top of the dithered base (ESO-ARISE's `dither`; the base row
# below is the undithered rival), so that what it learns is what the dither leaves. Seeds 0 and 1. Scored on 64
# training scenarios of EHSS-Realistic-v0 (not a suite):
#   ehss-gym study ablation agents/studies/plans/round12-realistic.yml --out results/agents/ablations/round12-realistic
env_id: ehss_gym/EHSS-Realistic-v0
base: eso-arise-tuned-realistic
timesteps: 3000000
seeds: [0, 1]
scenarios: 64
scenario_seed: 3000017
variants:
  ppo-250hz-dither15:
    algo: ppo
    hyperparams: residual-ppo-250hz.yml
    set: {ehss_gym.residual.base_kwargs: {dither: 0.15, dither_frequency: 250.0}}
  ppo-250hz-dither10:
    algo: ppo
    hyperparams: residual-ppo-250hz.yml
    set: {ehss_gym.residual.base_kwargs: {dither: 0.1, dither_frequency: 250.0}}
