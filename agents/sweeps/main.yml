# The committed learned agents (issue 11): every group 5 seeds x the decisions of its hyperparameter file, run folders
# results/agents/runs/<group>/s<seed>/ (config.json, evaluations.json, model.zip).
#   ehss-gym sweep agents/sweeps/main.yml                   # train what is missing, evaluate, report
#   ehss-gym sweep agents/sweeps/main.yml --stage report    # the tables again from the committed files
# Hyperparameters were picked on training-distribution scenarios only (results/agents/ablations/).
out: results/agents
seeds: [0, 1, 2, 3, 4]
suites: [nominal, paper, robust, wide, realistic, held-out]
groups:
  residual-ppo-robust:
    algo: ppo
    env: ehss_gym/EHSS-Robust-v0
    base: eso-arise-tuned
    hyperparams: agents/hyperparams/residual-ppo.yml
    label: residual PPO on eso-arise-tuned (robust)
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
    label: pure PPO (realistic)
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
    label: gain-scheduling PPO on eso-arise-tuned (robust)
  residual-ppo-250hz-wide:
    algo: ppo
    env: ehss_gym/EHSS-v0
    base: eso-arise-tpe-wide
    hyperparams: agents/hyperparams/residual-ppo-250hz.yml
    label: residual PPO at 250 Hz on eso-arise-tpe-wide
  residual-ppo-250hz-realistic:
    algo: ppo
    env: ehss_gym/EHSS-Realistic-v0
    base: eso-arise-tuned-realistic
    hyperparams: agents/hyperparams/residual-ppo-250hz.yml
    label: residual PPO at 250 Hz on eso-arise-tuned-realistic
  residual-ppo-hf-realistic:
    algo: ppo
    env: ehss_gym/EHSS-Realistic-v0
    base: eso-arise-tuned-realistic
    hyperparams: agents/hyperparams/residual-ppo-hf.yml
    label: residual PPO with a high-frequency price on eso-arise-tuned-realistic
  residual-ppo-guard-realistic:
    algo: ppo
    env: ehss_gym/EHSS-Realistic-v0
    base: eso-arise-tuned-realistic
    hyperparams: agents/hyperparams/residual-ppo-guard.yml
    label: residual PPO with a chatter guard on eso-arise-tuned-realistic
