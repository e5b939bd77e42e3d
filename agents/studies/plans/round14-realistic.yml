# Round 14 (issue 11): the 250 Hz residual on the compensated reference eso-arise-compensated-realistic (the
# realistic rival with the governed dither, the dead-zone feedforward and pressure feedback of
# results/agents/ablations/compensation-realistic-governed.md: 114 um at 3.1 % limit cycles on these 64 training
# scenarios). Round 13 trained the same residual on the ungoverned compensations and it bought 0.93-0.97x at two
# to three times the limit cycles; here the base backs its own dither off when the loop amplifies it, and a
# second variant adds the residual task's chatter guard (hf_guard 0.02: the residual fades out as the command's
# running RMS above 10 Hz rises from hf0 = 0.01 to the limit-cycle flag's 0.02). Seeds 0 and 1. Scored on 64
# training scenarios of EHSS-Realistic-v0 (not a suite):
#   ehss-gym study ablation agents/studies/plans/round14-realistic.yml --out results/agents/ablations/round14-realistic
env_id: ehss_gym/EHSS-Realistic-v0
base: eso-arise-compensated-realistic
timesteps: 3000000
seeds: [0, 1]
scenarios: 64
scenario_seed: 3000017
variants:
  ppo-250hz:
    algo: ppo
    hyperparams: residual-ppo-250hz.yml
  ppo-250hz-guard:
    algo: ppo
    hyperparams: residual-ppo-250hz.yml
    set: {ehss_gym.residual.hf_guard: 0.02}
