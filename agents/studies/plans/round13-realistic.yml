# Round 13 (issue 11): the 250 Hz residual on a compensated base. A hydraulics engineer's standard compensations
# on the realistic rival's command (results/agents/ablations/compensation-realistic.md, `python -m
# agents.studies.compensation`): with a 0.15 V dither at 250 Hz, a 0.12 V dead-zone feedforward and dynamic pressure
# feedback at 3e-7 V/Pa the base alone gets 118 um at the base's 5 % limit cycles on these 64 training scenarios,
# and 127 um against 182 um on 128 held-back ones, but with 10.9 % limit cycles against 6.2 %; without the dither
# (compensation-realistic-nodither.md: 0.05 V feedforward, 3e-7 V/Pa) 156 um at 7.0 %. Here the residual of
# residual-ppo-250hz.yml learns on top of each (ESO-ARISE's options through the residual task's base_kwargs; the
# base row below is the uncompensated rival). Seeds 0 and 1. Scored on 64 training scenarios of
# EHSS-Realistic-v0 (not a suite):
#   ehss-gym study ablation agents/studies/plans/round13-realistic.yml --out results/agents/ablations/round13-realistic
env_id: ehss_gym/EHSS-Realistic-v0
base: eso-arise-tuned-realistic
timesteps: 3000000
seeds: [0, 1]
scenarios: 64
scenario_seed: 3000017
variants:
  ppo-250hz-compensated:
    algo: ppo
    hyperparams: residual-ppo-250hz.yml
    set: {ehss_gym.residual.base_kwargs: {dither: 0.15, deadzone_ff: 0.12, pressure_feedback: 3.0e-7}}
  ppo-250hz-compensated-nodither:
    algo: ppo
    hyperparams: residual-ppo-250hz.yml
    set: {ehss_gym.residual.base_kwargs: {deadzone_ff: 0.05, pressure_feedback: 3.0e-7}}
