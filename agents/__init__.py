"""ehss-gym's learning half, above `ehss_gym` and `baselines` (the `rl` extra for what trains or loads SB3).

The library:
- `agents.tasks`: the learning tasks, a baseline controller composed with the plant env: the residual task
  (`ehss_gym/EHSS-Residual-v0`) and the gain-scheduling task (`ehss_gym/EHSS-GainSchedule-v0`);
- `agents.sb3`: Stable-Baselines3 glue: a Gymnasium `VectorEnv` as an SB3 `VecEnv`, CAPS-regularised SAC;
- `agents.train` (`ehss-gym train`) and its hyperparameter files `agents/hyperparams/*.yml`;
- `agents.episodes`: scored runs of a policy on fresh scenarios of a training distribution;
- `agents.sweep` (`ehss-gym sweep`): seeds x configurations trained, evaluated, aggregated across seeds;
- `agents.rivals` (`ehss-gym tune`): the classical rivals' gains, by grid and by TPE;
- `agents.seeds`: the seed of every training distribution and study, in one place.

The studies (`agents.studies`, `ehss-gym study NAME`): one-off experiments on training scenarios and their plans.
"""
