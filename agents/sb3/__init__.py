"""Stable-Baselines3 glue (the `rl` extra): `vecenv.SB3VecEnv`, a Gymnasium `VectorEnv` (e.g. the native
`EHSSVectorEnv` or a task's vector env) as an SB3 `VecEnv`; `caps.CapsSAC`, SAC regularised towards smooth
actions."""
