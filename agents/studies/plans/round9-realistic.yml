# Round 9 (issue 11): the two round-8 levers together. The high-frequency hinge (residual-ppo-hf.yml: c_hf 0.2
# beyond hf0 0.01, e0 10 um) let the 1 kHz residual keep its error gain on the seeds where it learned, at more
# limit cycles on the realistic suite than on training; the chatter guard (hf_guard 0.02) hands the valve back
# to the base as the command's running RMS above 10 Hz nears the limit-cycle threshold. Seeds 0-2: the hf
# group learned on seed 0 and not on 1 and 2. Scored on 64 training scenarios of EHSS-Realistic-v0 (not a suite):
#   ehss-gym study ablation agents/studies/plans/round9-realistic.yml --out results/agents/ablations/round9-realistic
env_id: ehss_gym/EHSS-Realistic-v0
base: eso-arise-tuned-realistic
timesteps: 1000000
seeds: [0, 1, 2]
scenarios: 64
scenario_seed: 3000017
variants:
  hf-guard: {algo: ppo, hyperparams: residual-ppo-hf.yml, set: {ehss_gym.residual.hf_guard: 0.02}}
