"""Agents on top of ehss-gym: the residual task, its SB3 training entry point and hyperparameters."""
