"""The learning tasks: a baseline controller composed with the plant env, registered by `ehss_gym` through
Gymnasium entry-point strings (so that `import ehss_gym` stays free of this package until a task is made).

- `residual`: `ehss_gym/EHSS-Residual-v0`, an agent's bounded correction on a base controller's command;
- `gain_schedule`: `ehss_gym/EHSS-GainSchedule-v0`, an agent's multipliers on ESO-ARISE's gains;
- `base`: what both share (`TaskVectorEnv`: the plant batch, the spaces, both autoreset modes, rendering; the
  plant observation, the single-env adapter, config checks).

Each task module also has the policy that scores a trained network on the raw plant task
(`policy_from_submission`, the submission wrappers "residual" and "gains").
"""
