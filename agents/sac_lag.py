"""SAC-Lagrangian: SAC with a cost critic Q_c and a Lagrange multiplier (off-policy, on SB3).

* A :class:`CostReplayBuffer` stores ``info["cost"]`` beside the reward.
* A cost critic Q_c(s, a) (its own MLP pair and target, min over none: the *mean* of two heads,
  since an optimistic minimum would under-estimate the cost) learns
  ``c + gamma_c (1 - done) Q_c'(s', a')`` with a' from the current actor.
* The actor minimises ``alpha log pi - Q_r + lambda Q_c`` (Ha et al. 2020, "Learning to walk
  in the real world with minimal human effort"; the SAC-Lag of Safety-Gymnasium's baselines).
* lambda moves every ``lambda_update_interval`` gradient calls against J_c, the
  (importance-weighted) mean episode cost of the last ``window`` finished episodes, by PID or
  Adam (:class:`agents.ppo_lag.Lagrange`).
"""

from __future__ import annotations

from collections import deque
from typing import Any, NamedTuple

import numpy as np
import torch as th
from stable_baselines3 import SAC
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.utils import polyak_update
from torch.nn import functional as F

from agents.ppo_lag import Lagrange, LagrangianMixin


class CostReplayBufferSamples(NamedTuple):
    observations: th.Tensor
    actions: th.Tensor
    next_observations: th.Tensor
    dones: th.Tensor
    rewards: th.Tensor
    costs: th.Tensor
    discounts: th.Tensor | None = None


class CostReplayBuffer(ReplayBuffer):
    """SB3's replay buffer plus the step cost ``info["cost"]`` (no memory optimisation)."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        if self.optimize_memory_usage:
            raise ValueError("CostReplayBuffer does not support optimize_memory_usage")
        self.costs = np.zeros((self.buffer_size, self.n_envs), dtype=np.float32)

    def add(self, obs, next_obs, action, reward, done, infos) -> None:
        self.costs[self.pos] = np.array([float(i.get("cost", 0.0)) for i in infos], dtype=np.float32)
        super().add(obs, next_obs, action, reward, done, infos)

    def _get_samples(self, batch_inds: np.ndarray, env=None) -> CostReplayBufferSamples:
        # the global RNG, as SB3 itself: seeded by the run seed (set_random_seed)
        env_indices = np.random.randint(0, high=self.n_envs, size=(len(batch_inds),))  # noqa: NPY002
        b, e = batch_inds, env_indices
        data = (
            self._normalize_obs(self.observations[b, e, :], env),
            self.actions[b, e, :],
            self._normalize_obs(self.next_observations[b, e, :], env),
            (self.dones[b, e] * (1 - self.timeouts[b, e])).reshape(-1, 1),
            self._normalize_reward(self.rewards[b, e].reshape(-1, 1), env),
            self.costs[b, e].reshape(-1, 1),
        )
        return CostReplayBufferSamples(*tuple(map(self.to_torch, data)))


class SACLag(LagrangianMixin, SAC):
    """SAC-Lagrangian (see the module docstring). Extra arguments: ``cost_limit``,
    ``lagrangian`` (keys of :data:`agents.ppo_lag.LAGRANGE_DEFAULTS`), ``cost_gamma``,
    ``lambda_update_interval`` (gradient calls between multiplier updates)."""

    def __init__(
        self,
        policy: Any,
        env: Any,
        cost_limit: float = 0.01,
        lagrangian: dict | None = None,
        cost_gamma: float = 0.99,
        lambda_update_interval: int = 50,
        **kwargs: Any,
    ) -> None:
        self.cost_limit = float(cost_limit)
        self.lagrangian_kwargs = dict(lagrangian or {})
        self.cost_gamma = float(cost_gamma)
        self.lambda_update_interval = int(lambda_update_interval)
        kwargs.setdefault("replay_buffer_class", CostReplayBuffer)
        super().__init__(policy, env, **kwargs)

    def _setup_model(self) -> None:
        super()._setup_model()
        # a second critic of the policy's architecture for the cost, with its own target
        self.cost_critic = self.policy.make_critic(features_extractor=None)
        self.cost_critic_target = self.policy.make_critic(features_extractor=None)
        self.cost_critic_target.load_state_dict(self.cost_critic.state_dict())
        self.cost_critic_target.set_training_mode(False)
        self.cost_critic.optimizer = self.policy.optimizer_class(
            self.cost_critic.parameters(), lr=self.lr_schedule(1), **self.policy.optimizer_kwargs
        )
        self.cost_critic.to(self.device)
        self.cost_critic_target.to(self.device)
        self.lagrange = Lagrange(self.cost_limit, **self.lagrangian_kwargs)
        self._episode_costs: deque[tuple[float, float]] = deque(maxlen=int(self.lagrange.cfg["window"]))
        self._running_cost = np.zeros(self.n_envs, dtype=np.float64)
        self._train_calls = 0
        self.lagrange_log: list[dict[str, float]] = []

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        names, other = super()._get_torch_save_params()
        return [*names, "cost_critic", "cost_critic_target", "cost_critic.optimizer"], other

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "lagrange", "_episode_costs"]

    def _store_transition(self, replay_buffer, buffer_action, new_obs, reward, dones, infos) -> None:
        self._track_episode_costs(np.array([float(i.get("cost", 0.0)) for i in infos]), dones, infos)
        super()._store_transition(replay_buffer, buffer_action, new_obs, reward, dones, infos)

    def _maybe_update_lambda(self) -> None:
        self._train_calls += 1
        if self._train_calls % self.lambda_update_interval or not self._episode_costs:
            return
        self._update_lagrange()

    def train(self, gradient_steps: int, batch_size: int = 64) -> None:
        """SB3's ``SAC.train`` plus the cost critic and the lambda-weighted cost in the actor loss."""
        self._maybe_update_lambda()
        lam = self.lagrange.lam
        self.policy.set_training_mode(True)
        optimizers = [self.actor.optimizer, self.critic.optimizer, self.cost_critic.optimizer]
        if self.ent_coef_optimizer is not None:
            optimizers += [self.ent_coef_optimizer]
        self._update_learning_rate(optimizers)
        actor_losses, critic_losses, cost_losses, ent_coefs = [], [], [], []
        for gradient_step in range(gradient_steps):
            data = self.replay_buffer.sample(batch_size, env=self._vec_normalize_env)
            if self.use_sde:
                self.actor.reset_noise()
            actions_pi, log_prob = self.actor.action_log_prob(data.observations)
            log_prob = log_prob.reshape(-1, 1)
            if self.ent_coef_optimizer is not None and self.log_ent_coef is not None:
                ent_coef = th.exp(self.log_ent_coef.detach())
                ent_loss = -(self.log_ent_coef * (log_prob + self.target_entropy).detach()).mean()
                self.ent_coef_optimizer.zero_grad()
                ent_loss.backward()
                self.ent_coef_optimizer.step()
            else:
                ent_coef = self.ent_coef_tensor
            ent_coefs.append(ent_coef.item())
            with th.no_grad():
                next_a, next_logp = self.actor.action_log_prob(data.next_observations)
                nq = th.cat(self.critic_target(data.next_observations, next_a), dim=1)
                nq = th.min(nq, dim=1, keepdim=True)[0] - ent_coef * next_logp.reshape(-1, 1)
                target_q = data.rewards + (1 - data.dones) * self.gamma * nq
                nqc = th.cat(self.cost_critic_target(data.next_observations, next_a), dim=1).mean(
                    1, keepdim=True
                )
                target_qc = data.costs + (1 - data.dones) * self.cost_gamma * nqc
            critic_loss = 0.5 * sum(
                F.mse_loss(q, target_q) for q in self.critic(data.observations, data.actions)
            )
            self.critic.optimizer.zero_grad()
            critic_loss.backward()
            self.critic.optimizer.step()
            cost_loss = 0.5 * sum(
                F.mse_loss(q, target_qc) for q in self.cost_critic(data.observations, data.actions)
            )
            self.cost_critic.optimizer.zero_grad()
            cost_loss.backward()
            self.cost_critic.optimizer.step()
            q_pi = th.min(th.cat(self.critic(data.observations, actions_pi), dim=1), dim=1, keepdim=True)[0]
            qc_pi = th.cat(self.cost_critic(data.observations, actions_pi), dim=1).mean(1, keepdim=True)
            actor_loss = (ent_coef * log_prob - q_pi + lam * qc_pi).mean() / (1.0 + lam)
            self.actor.optimizer.zero_grad()
            actor_loss.backward()
            self.actor.optimizer.step()
            actor_losses.append(actor_loss.item())
            critic_losses.append(critic_loss.item())
            cost_losses.append(cost_loss.item())
            if gradient_step % self.target_update_interval == 0:
                polyak_update(self.critic.parameters(), self.critic_target.parameters(), self.tau)
                polyak_update(self.cost_critic.parameters(), self.cost_critic_target.parameters(), self.tau)
                polyak_update(self.batch_norm_stats, self.batch_norm_stats_target, 1.0)
        self._n_updates += gradient_steps
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/ent_coef", np.mean(ent_coefs))
        self.logger.record("train/actor_loss", np.mean(actor_losses))
        self.logger.record("train/critic_loss", np.mean(critic_losses))
        self.logger.record("train/cost_critic_loss", np.mean(cost_losses))
