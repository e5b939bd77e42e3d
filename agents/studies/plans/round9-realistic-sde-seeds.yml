# Round 9 (issue 11), the gSDE residual over 3M decisions (round9-realistic-sde-3m.yml) on three more seeds: of
# seeds 0 and 1 one learned (115 um at 3 %) and one did not (170 um), the pattern of the hf group.
# Exploration that does not chatter. In the Lagrangian run of round9-realistic-lagrange.yml the
# rollouts' capped hinge sat at its cap (1, a running RMS above 10 Hz of at least 2 hf0 = 0.02) from the second
# rollout on, with the policy's std unchanged at its initial 0.135: PPO's white exploration noise at 1 kHz (0.0135
# in command units at scale 0.1) already drives the closed loop's command to the evaluator's limit-cycle level, so
# any price on the command's high frequencies is a price on exploring. gSDE (Raffin et al. 2022, SB3's use_sde)
# draws the exploration as a function of the policy's latent state with a matrix held over each rollout
# (sde_sample_freq -1), a noise that moves only as the state moves; its scale set so that the initial action
# noise is of the order of log_std -2's (64 latent tanh units of about 0.5: log_std -3.5). On the hf residual
# (residual-ppo-hf.yml). Seeds 0 and 1. Scored on 64 training scenarios of EHSS-Realistic-v0 (not a suite):
#   ehss-gym study ablation agents/studies/plans/round9-realistic-sde-seeds.yml --out results/agents/ablations/round9-realistic-sde-seeds
env_id: ehss_gym/EHSS-Realistic-v0
base: eso-arise-tuned-realistic
timesteps: 3000000
seeds: [2, 3, 4]
scenarios: 64
scenario_seed: 3000017
variants:
  hf-sde: {algo: ppo, hyperparams: residual-ppo-hf.yml, set: {use_sde: true, sde_sample_freq: -1, policy_kwargs.log_std_init: -3.5}}
