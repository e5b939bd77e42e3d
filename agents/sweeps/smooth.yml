# The smooth learned agents of issue 11 (hyperparameters picked on training scenarios by the ablation in
# results/agents/ablations/): 5 seeds per group, 1M decisions per seed.
#   ehss-gym sweep agents/sweeps/smooth.yml --stage train
out: results/agents
seeds: [0, 1, 2, 3, 4]
suites: [nominal, paper, robust, wide, realistic, held-out]
groups:
  residual-ppo-realistic:
    algo: ppo
    env: ehss_gym/EHSS-Realistic-v0
    base: eso-arise-tuned-realistic
    hyperparams: agents/hyperparams/residual-ppo.yml
    label: residual PPO on eso-arise-tuned-realistic
  pure-ppo-realistic:
    algo: ppo
    env: ehss_gym/EHSS-Realistic-v0
    base: none
    hyperparams: agents/hyperparams/pure-ppo.yml
    label: pure PPO
  residual-ppo-robust:
    algo: ppo
    env: ehss_gym/EHSS-Robust-v0
    base: eso-arise-tuned
    hyperparams: agents/hyperparams/residual-ppo.yml
    label: residual PPO on eso-arise-tuned
