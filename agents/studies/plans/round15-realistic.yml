# Round 15 (issue 11): the 1 kHz residual on the compensated reference eso-arise-compensated-realistic (114 um at
# 3.1 % limit cycles on these 64 training scenarios). Round 14 trained the 250 Hz residual on it and it learned
# nothing that lasted; the 1 kHz residual with the command's change priced (c_du 0.02, residual-ppo.yml) is the
# one that gained most on the uncompensated rival at 1M decisions (120 um with 6 % limit cycles against its 158 um
# at 5 %), and its chatter-guarded form (residual-ppo-guard.yml, select: best) the best training-scenario residual
# of round 8. Seeds 0 and 1. Scored on 64 training scenarios of EHSS-Realistic-v0 (not a suite):
#   ehss-gym study ablation agents/studies/plans/round15-realistic.yml --out results/agents/ablations/round15-realistic
env_id: ehss_gym/EHSS-Realistic-v0
base: eso-arise-compensated-realistic
timesteps: 1000000
seeds: [0, 1]
scenarios: 64
scenario_seed: 3000017
variants:
  ppo-1khz:
    algo: ppo
    hyperparams: residual-ppo.yml
  ppo-1khz-guard:
    algo: ppo
    hyperparams: residual-ppo-guard.yml
