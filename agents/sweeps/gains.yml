# The gain schedulers' final groups (issue 11 item 2): PPO on the gain-scheduling task on top of each training
# distribution's tuned rival, 5 seeds each, run folders results/agents/runs/<group>/s<seed>/.
# `ehss-gym sweep agents/sweeps/gains.yml --stage train` trains them (resumable); --stage evaluate / report score
# them on the suites with their references.
out: results/agents
seeds: [0, 1, 2, 3, 4]
suites: [nominal, paper, robust, wide, realistic, held-out]
groups:
  gains-ppo-realistic:
    algo: ppo
    env: ehss_gym/EHSS-Realistic-v0
    base: eso-arise-tuned-realistic
    hyperparams: agents/hyperparams/gains-ppo.yml
    label: gain-scheduling PPO on eso-arise-tuned-realistic
  gains-ppo-wide:
    algo: ppo
    env: ehss_gym/EHSS-v0
    base: eso-arise-tuned-wide
    hyperparams: agents/hyperparams/gains-ppo.yml
    label: gain-scheduling PPO on eso-arise-tuned-wide
  gains-ppo-robust:
    algo: ppo
    env: ehss_gym/EHSS-Robust-v0
    base: eso-arise-tuned
    hyperparams: agents/hyperparams/gains-ppo.yml
    label: gain-scheduling PPO on eso-arise-tuned
