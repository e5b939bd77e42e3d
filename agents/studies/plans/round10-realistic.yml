# Round 10 (issue 11): state-dependent exploration (gSDE) for the 250 Hz residual. Round 9's gSDE on the 1 kHz hf
# residual was the smoothest residual yet (2 % limit cycles over 5 seeds against the base's 5 %), but every seed
# chattered once it had learned and its pooled error stayed at 0.97x the base's; the 250 Hz residual of the
# realistic group (residual-ppo-250hz.yml) learned the most error (119 um on these scenarios) and chattered from
# 1.5M decisions on (8 % limit cycles in the end). Here the two are combined: gSDE with its matrix held over
# each rollout (sde_sample_freq -1) and an initial action noise of the order of log_std -2's (log_std_init -3.5,
# as in round 9), alone and with the error observed on the 10 um scale (half the decision-to-decision jitter
# under sensor noise, round 2). Seed 0 only: both variants chattered on every evaluation scenario from their first
# evaluation (500k decisions) on, so seed 1 was not run. Scored on 64 training scenarios of EHSS-Realistic-v0 (not a suite):
#   ehss-gym study ablation agents/studies/plans/round10-realistic.yml --out results/agents/ablations/round10-realistic
env_id: ehss_gym/EHSS-Realistic-v0
base: eso-arise-tuned-realistic
timesteps: 3000000
seeds: [0]
scenarios: 64
scenario_seed: 3000017
variants:
  ppo-250hz-sde:
    algo: ppo
    hyperparams: residual-ppo-250hz.yml
    set: {use_sde: true, sde_sample_freq: -1, policy_kwargs.log_std_init: -3.5}
  ppo-250hz-sde-e10:
    algo: ppo
    hyperparams: residual-ppo-250hz.yml
    set: {use_sde: true, sde_sample_freq: -1, policy_kwargs.log_std_init: -3.5, ehss_gym.residual.e0: 1.0e-5}
