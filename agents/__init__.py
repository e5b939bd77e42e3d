"""Stable-Baselines3 agents for ehss-gym (needs the `rl` extra): the SB3 VecEnv over the batched env
(`sb3_vecenv`), the residual task (`residual`), its training entry point (`train`) and hyperparameters, the
tuning of the classical rival (`tune`), scored runs on fresh scenarios (`episodes`), seeds x configurations
(`sweep`) and their aggregation across seeds (`aggregate`), CAPS-regularised SAC (`caps`) and ablations of
variants on training scenarios (`ablation`)."""
