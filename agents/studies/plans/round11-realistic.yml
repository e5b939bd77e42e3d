# Round 11 (issue 11): the tracking reward's error floor eps. The reward is the per-step log of the error,
# max(0, log10(e_max / sqrt(e^2 + eps^2))), a geometric mean over time, with its floor at 0.1 um: every decade
# down to 0.1 um is worth the same, so shaving an already small error by raising the loop's gain pays as much
# as removing the large errors at the reference's reversals and sticking friction, which make the metric (mean
# |e|, a linear one). The chattering 250 Hz residuals of rounds 5-10 did exactly that: on their evaluation
# scenarios the median error fell from the base's 134 um to 54 um while the IQM rose to 1.06 mm with 100 %
# limit cycles (round 10). Here the floor is raised to 20 um and 100 um (position noise is 0.1-1 um, the base's
# median mean |e| on these scenarios about 130 um), so that errors below it earn nothing more and the gradient
# is on the large ones. On the 250 Hz residual (residual-ppo-250hz.yml). Seeds 0 and 1. Scored on 64 training
# scenarios of EHSS-Realistic-v0 (not a suite):
#   ehss-gym study ablation agents/studies/plans/round11-realistic.yml --out results/agents/ablations/round11-realistic
env_id: ehss_gym/EHSS-Realistic-v0
base: eso-arise-tuned-realistic
timesteps: 3000000
seeds: [0, 1]
scenarios: 64
scenario_seed: 3000017
variants:
  ppo-250hz-eps20: {algo: ppo, hyperparams: residual-ppo-250hz.yml, set: {ehss_gym.residual.eps: 2.0e-5}}
  ppo-250hz-eps100: {algo: ppo, hyperparams: residual-ppo-250hz.yml, set: {ehss_gym.residual.eps: 1.0e-4}}
