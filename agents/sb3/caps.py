"""CAPS: SAC whose actor is regularised towards smooth actions (Mysore et al. 2021, "Regularizing action
policies for smooth control with reinforcement learning", ICRA).

The actor's loss gets two terms on the deterministic action pi(s) = tanh(mu(s)) (action units):

    L_actor = L_SAC + lambda_T mean ||pi(s_t) - pi(s_(t+1))||_2 + lambda_S mean ||pi(s_t) - pi(s~_t)||_2

with (s_t, s_(t+1)) the consecutive states of the replay batch's transitions (observation, next observation)
and s~_t ~ N(s_t, sigma^2 I) a perturbed copy of s_t (sigma in the observation's units). The temporal term
asks for small changes between decisions, the spatial term for a policy that does not turn small
observation differences (sensor noise) into large action differences. Everything else is SB3's SAC.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch as th
from stable_baselines3 import SAC
from stable_baselines3.common.utils import polyak_update
from torch.nn import functional as F


def caps_terms(actor: Any, obs: th.Tensor, next_obs: th.Tensor, sigma: float) -> tuple[th.Tensor, th.Tensor]:
    """(temporal, spatial) CAPS terms of `actor` (SB3's SAC actor) on a batch: the mean Euclidean distance of
    its deterministic actions between consecutive states and between states and their N(0, sigma^2)
    perturbations."""
    action = actor(obs, deterministic=True)
    temporal = th.linalg.vector_norm(action - actor(next_obs, deterministic=True), dim=1).mean()
    perturbed = obs + sigma * th.randn_like(obs)
    spatial = th.linalg.vector_norm(action - actor(perturbed, deterministic=True), dim=1).mean()
    return temporal, spatial


class CapsSAC(SAC):
    """SB3's SAC with the CAPS terms (module docstring) in the actor's loss.

    Args:
        lambda_t: weight lambda_T of the temporal term (>= 0).
        lambda_s: weight lambda_S of the spatial term (>= 0).
        caps_sigma: standard deviation sigma of the spatial perturbation, in observation units (> 0).
        *args, **kwargs: SAC's.
    """

    def __init__(self, *args: Any, lambda_t: float = 0.0, lambda_s: float = 0.0, caps_sigma: float = 0.05,
                 **kwargs: Any) -> None:
        for name, value, low in (("lambda_t", lambda_t, 0.0), ("lambda_s", lambda_s, 0.0)):
            if not np.isfinite(value) or value < low:
                raise ValueError(f"CAPS {name} must be a finite number >= 0, got {value!r}")
        if not np.isfinite(caps_sigma) or caps_sigma <= 0:
            raise ValueError(f"CAPS caps_sigma must be a finite number > 0, got {caps_sigma!r}")
        self.lambda_t, self.lambda_s, self.caps_sigma = float(lambda_t), float(lambda_s), float(caps_sigma)
        super().__init__(*args, **kwargs)

    def train(self, gradient_steps: int, batch_size: int = 64) -> None:
        # SB3 2.x's SAC.train (stable_baselines3/sac/sac.py) with the CAPS terms added to the actor's loss;
        # SAC has no hook for an extra actor loss, so the loop is repeated here (no SDE, n-step or batch norm
        # differences: the same calls in the same order).
        self.policy.set_training_mode(True)
        optimizers = [self.actor.optimizer, self.critic.optimizer]
        if self.ent_coef_optimizer is not None:
            optimizers += [self.ent_coef_optimizer]
        self._update_learning_rate(optimizers)

        ent_coef_losses, ent_coefs, actor_losses, critic_losses, temporals, spatials = [], [], [], [], [], []
        for gradient_step in range(gradient_steps):
            replay_data = self.replay_buffer.sample(batch_size, env=self._vec_normalize_env)
            discounts = replay_data.discounts if replay_data.discounts is not None else self.gamma
            if self.use_sde:
                self.actor.reset_noise()
            actions_pi, log_prob = self.actor.action_log_prob(replay_data.observations)
            log_prob = log_prob.reshape(-1, 1)

            ent_coef_loss = None
            if self.ent_coef_optimizer is not None and self.log_ent_coef is not None:
                ent_coef = th.exp(self.log_ent_coef.detach())
                ent_coef_loss = -(self.log_ent_coef * (log_prob + self.target_entropy).detach()).mean()
                ent_coef_losses.append(ent_coef_loss.item())
            else:
                ent_coef = self.ent_coef_tensor
            ent_coefs.append(ent_coef.item())
            if ent_coef_loss is not None and self.ent_coef_optimizer is not None:
                self.ent_coef_optimizer.zero_grad()
                ent_coef_loss.backward()
                self.ent_coef_optimizer.step()

            with th.no_grad():
                next_actions, next_log_prob = self.actor.action_log_prob(replay_data.next_observations)
                next_q_values = th.cat(self.critic_target(replay_data.next_observations, next_actions), dim=1)
                next_q_values, _ = th.min(next_q_values, dim=1, keepdim=True)
                next_q_values = next_q_values - ent_coef * next_log_prob.reshape(-1, 1)
                target_q_values = replay_data.rewards + (1 - replay_data.dones) * discounts * next_q_values
            current_q_values = self.critic(replay_data.observations, replay_data.actions)
            critic_loss = 0.5 * sum(F.mse_loss(current_q, target_q_values) for current_q in current_q_values)
            critic_losses.append(critic_loss.item())
            self.critic.optimizer.zero_grad()
            critic_loss.backward()
            self.critic.optimizer.step()

            q_values_pi = th.cat(self.critic(replay_data.observations, actions_pi), dim=1)
            min_qf_pi, _ = th.min(q_values_pi, dim=1, keepdim=True)
            actor_loss = (ent_coef * log_prob - min_qf_pi).mean()
            if self.lambda_t > 0 or self.lambda_s > 0:  # else SAC exactly (the terms draw random numbers)
                temporal, spatial = caps_terms(self.actor, replay_data.observations,
                                               replay_data.next_observations, self.caps_sigma)
                actor_loss = actor_loss + self.lambda_t * temporal + self.lambda_s * spatial
                temporals.append(temporal.item())
                spatials.append(spatial.item())
            actor_losses.append(actor_loss.item())
            self.actor.optimizer.zero_grad()
            actor_loss.backward()
            self.actor.optimizer.step()

            if gradient_step % self.target_update_interval == 0:
                polyak_update(self.critic.parameters(), self.critic_target.parameters(), self.tau)
                polyak_update(self.batch_norm_stats, self.batch_norm_stats_target, 1.0)

        self._n_updates += gradient_steps
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/ent_coef", np.mean(ent_coefs))
        self.logger.record("train/actor_loss", np.mean(actor_losses))
        self.logger.record("train/critic_loss", np.mean(critic_losses))
        if temporals:
            self.logger.record("train/caps_temporal", np.mean(temporals))
            self.logger.record("train/caps_spatial", np.mean(spatials))
        if ent_coef_losses:
            self.logger.record("train/ent_coef_loss", np.mean(ent_coef_losses))
