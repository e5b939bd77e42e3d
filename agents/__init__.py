"""Stable-Baselines3 agents for ehss-gym (needs the `rl` extra)."""
