# Round 16 (issue 11): SAC at the committed groups' budget, 1M decisions, as the issue asks of pure RL ("PPO and
# SAC at the same budget, reported as it is"); the earlier SAC rows (residual.md) had 500k. Two variants, each the
# SAC counterpart of a committed PPO group: pure SAC (base none, 5 ms low-pass, select: best every 250k, as
# pure-ppo.yml) and the residual SAC on the realistic rival with the command's change priced (c_du 0.02, no
# low-pass, the last policy, as residual-ppo.yml). SAC over 128 native envs with one gradient step per vector step
# (sac-many.yml). Seeds 0 and 1. Scored on 64 training scenarios of EHSS-Realistic-v0 (not a suite):
#   ehss-gym study ablation agents/studies/plans/round16-sac.yml --out results/agents/ablations/round16-sac
env_id: ehss_gym/EHSS-Realistic-v0
base: eso-arise-tuned-realistic
timesteps: 1000000
seeds: [0, 1]
scenarios: 64
scenario_seed: 3000017
variants:
  pure-sac:
    algo: sac
    hyperparams: sac-many.yml
    base: none
    set: {ehss_gym.checkpoint_freq: 250000, ehss_gym.select: best}
  sac-du02:
    algo: sac
    hyperparams: sac-many.yml
    set: {ehss_gym.residual.tau: 0.0, ehss_gym.residual.c_du: 0.02}
