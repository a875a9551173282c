"""PPO-Lagrangian with a separate cost critic and cost advantage (OmniSafe's PPOLag, on SB3).

What differs from PPO on ``r - lambda c`` (the old ``ppo_lagrangian`` of this folder, whose one
critic chased the moving target ``r - lambda c``):

* a **cost critic** V_c (its own MLP and optimiser) learns the expected future episode cost,
  undiscounted by default (``cost_gamma = 1``): with the chance cost of SpeedAdvisory-v1 (1 at
  the first exceedance of 0.8) V_c(s) is the probability of a violation from s on;
* the reward critic learns the reward alone; GAE gives a reward advantage A_r and a cost
  advantage A_c, and the policy's advantage is ``(A_r - lambda A_c) / (1 + lambda)``
  (OmniSafe, ``PPOLag._compute_adv_surrogate``), standardised as PPO does;
* lambda moves once per rollout against J_c, the (importance-weighted) mean episode cost of
  the last ``window`` finished training episodes, with a feasible limit (0.01 = 1 %), by PID
  (Stooke, Achiam & Abbeel 2020) or by Adam on ``-lambda (J_c - d)`` (OmniSafe's Lagrange).

The cost of a step is ``info["cost"]`` and an episode's importance weight
``info["importance_weight"]`` (1 when absent), read from the vector env's infos.
"""

from __future__ import annotations

from collections import deque
from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3 import PPO
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.utils import obs_as_tensor

from railwind.errors import check_keywords

LAGRANGE_DEFAULTS: dict[str, Any] = {
    "method": "pid",  # "pid" or "adam"
    "lambda_init": 1.0,
    "kp": 0.0,
    "ki": 1.0,
    "kd": 0.0,
    "lambda_lr": 0.05,  # Adam's learning rate (method "adam")
    "lambda_max": 1000.0,
    "window": 100,  # finished episodes in J_c
}


class CostRolloutBuffer(RolloutBuffer):
    """SB3's rollout buffer plus per-step costs, cost values, cost returns and advantages."""

    def reset(self) -> None:
        shape = (self.buffer_size, self.n_envs)
        self.costs = np.zeros(shape, dtype=np.float32)
        self.cost_values = np.zeros(shape, dtype=np.float32)
        self.cost_returns = np.zeros(shape, dtype=np.float32)
        self.cost_advantages = np.zeros(shape, dtype=np.float32)
        self.reward_advantages = np.zeros(shape, dtype=np.float32)
        super().reset()

    def compute_cost_gae(
        self, last_cost_values: np.ndarray, dones: np.ndarray, gamma: float, lam: float
    ) -> None:
        """GAE(lambda) of the cost, as :meth:`RolloutBuffer.compute_returns_and_advantage`."""
        last = 0.0
        for step in reversed(range(self.buffer_size)):
            if step == self.buffer_size - 1:
                nonterminal = 1.0 - dones.astype(np.float32)
                next_v = last_cost_values
            else:
                nonterminal = 1.0 - self.episode_starts[step + 1]
                next_v = self.cost_values[step + 1]
            delta = self.costs[step] + gamma * next_v * nonterminal - self.cost_values[step]
            last = delta + gamma * lam * nonterminal * last
            self.cost_advantages[step] = last
        self.cost_returns = self.cost_advantages + self.cost_values


class Lagrange:
    """The multiplier: PID (Stooke et al. 2020) or Adam (OmniSafe) on the error J_c - d."""

    def __init__(self, cost_limit: float, **kw: Any) -> None:
        check_keywords(kw, LAGRANGE_DEFAULTS, "Lagrange")
        c = {**LAGRANGE_DEFAULTS, **kw}
        if c["method"] not in ("pid", "adam"):
            raise ValueError(f"lagrangian.method={c['method']!r} is not one of 'pid', 'adam'")
        if not cost_limit >= 0.0:
            raise ValueError(f"cost_limit={cost_limit!r} must be >= 0")
        self.cfg, self.cost_limit = c, float(cost_limit)
        self.lam = float(c["lambda_init"])
        self.integral = float(c["lambda_init"])
        self.prev_jc: float | None = None
        self._param = th.tensor(self.lam, requires_grad=True)
        self._opt = th.optim.Adam([self._param], lr=float(c["lambda_lr"]))

    def update(self, jc: float) -> float:
        c, e = self.cfg, jc - self.cost_limit
        if c["method"] == "adam":
            self._opt.zero_grad()
            (-self._param * e).backward()
            self._opt.step()
            with th.no_grad():
                self._param.clamp_(0.0, float(c["lambda_max"]))
            self.lam = float(self._param.item())
        else:
            self.integral = max(0.0, self.integral + c["ki"] * e)
            deriv = 0.0 if self.prev_jc is None else max(0.0, jc - self.prev_jc)
            self.prev_jc = jc
            self.lam = float(np.clip(c["kp"] * e + self.integral + c["kd"] * deriv, 0.0, c["lambda_max"]))
        return self.lam


def _mlp(n_in: int, arch: list[int]) -> th.nn.Sequential:
    layers: list[th.nn.Module] = []
    for n in arch:
        layers += [th.nn.Linear(n_in, n), th.nn.Tanh()]
        n_in = n
    layers.append(th.nn.Linear(n_in, 1))
    return th.nn.Sequential(*layers)


class LagrangianMixin:
    """The episode-cost window and multiplier update shared by :class:`PPOLag` and
    ``agents.sac_lag.SACLag`` (they own ``lagrange``, ``_episode_costs``, ``_running_cost`` and
    ``lagrange_log``)."""

    def _track_episode_costs(self, costs: np.ndarray, dones: np.ndarray, infos: list[dict]) -> None:
        self._running_cost += costs
        for i, done in enumerate(dones):
            if done:
                w = float(infos[i].get("importance_weight", 1.0))
                self._episode_costs.append((float(self._running_cost[i]), w))
                self._running_cost[i] = 0.0

    def _update_lagrange(self) -> float:
        """One multiplier update on the importance-weighted mean cost of the episode window,
        logged to SB3's logger and ``lagrange_log``."""
        c, w = np.array(self._episode_costs).T
        jc = float(np.sum(c * w) / np.sum(w))
        lam = self.lagrange.update(jc)
        self.logger.record("lagrange/lambda", lam)
        self.logger.record("lagrange/episode_cost", jc)
        self.lagrange_log.append(
            {
                "timesteps": int(self.num_timesteps),
                "lambda": lam,
                "episode_cost": jc,
                "episodes_in_window": len(self._episode_costs),
            }
        )
        return lam


class PPOLag(LagrangianMixin, PPO):
    """PPO-Lagrangian with a separate cost critic (see the module docstring).

    Extra arguments: ``cost_limit`` (the limit d of the mean episode cost), ``lagrangian``
    (keys of :data:`LAGRANGE_DEFAULTS`), ``cost_gamma`` and ``cost_gae_lambda`` (the cost's
    discount and GAE lambda), ``cost_net_arch`` and ``cost_learning_rate`` (the cost critic).
    The multiplier history is in ``self.lagrange_log`` (one row per rollout).
    """

    def __init__(
        self,
        policy: Any,
        env: Any,
        cost_limit: float = 0.01,
        lagrangian: dict | None = None,
        cost_gamma: float = 1.0,
        cost_gae_lambda: float = 0.95,
        cost_net_arch: list[int] | None = None,
        cost_learning_rate: float = 1e-3,
        **kwargs: Any,
    ) -> None:
        self.cost_limit = float(cost_limit)
        self.lagrangian_kwargs = dict(lagrangian or {})
        self.cost_gamma, self.cost_gae_lambda = float(cost_gamma), float(cost_gae_lambda)
        self.cost_net_arch = list(cost_net_arch or [64, 64])
        self.cost_learning_rate = float(cost_learning_rate)
        kwargs.setdefault("rollout_buffer_class", CostRolloutBuffer)
        super().__init__(policy, env, **kwargs)

    def _setup_model(self) -> None:
        super()._setup_model()
        n_in = int(np.prod(self.observation_space.shape))
        self.cost_critic = _mlp(n_in, self.cost_net_arch).to(self.device)
        self.cost_optimizer = th.optim.Adam(self.cost_critic.parameters(), lr=self.cost_learning_rate)
        self.lagrange = Lagrange(self.cost_limit, **self.lagrangian_kwargs)
        self._episode_costs: deque[tuple[float, float]] = deque(maxlen=int(self.lagrange.cfg["window"]))
        self._running_cost = np.zeros(self.n_envs, dtype=np.float64)
        self.lagrange_log: list[dict[str, float]] = []

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        names, other = super()._get_torch_save_params()
        return [*names, "cost_critic", "cost_optimizer"], other

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "lagrange", "_episode_costs"]

    def predict_cost_values(self, obs: np.ndarray) -> np.ndarray:
        with th.no_grad():
            x = obs_as_tensor(np.asarray(obs, dtype=np.float32), self.device).reshape(len(obs), -1)
            return self.cost_critic(x).cpu().numpy().reshape(-1)

    def collect_rollouts(self, env, callback, rollout_buffer, n_rollout_steps: int) -> bool:
        """SB3's ``OnPolicyAlgorithm.collect_rollouts`` plus costs, cost values and lambda."""
        assert self._last_obs is not None, "No previous observation was provided"
        self.policy.set_training_mode(False)
        n_steps = 0
        rollout_buffer.reset()
        if self.use_sde:
            self.policy.reset_noise(env.num_envs)
        callback.on_rollout_start()
        while n_steps < n_rollout_steps:
            if self.use_sde and self.sde_sample_freq > 0 and n_steps % self.sde_sample_freq == 0:
                self.policy.reset_noise(env.num_envs)
            with th.no_grad():
                actions, values, log_probs = self.policy(obs_as_tensor(self._last_obs, self.device))
            actions = actions.cpu().numpy()
            clipped = actions
            if isinstance(self.action_space, spaces.Box):
                clipped = (
                    self.policy.unscale_action(actions)
                    if self.policy.squash_output
                    else np.clip(actions, self.action_space.low, self.action_space.high)
                )
            cost_values = self.predict_cost_values(self._last_obs)
            new_obs, rewards, dones, infos = env.step(clipped)
            self.num_timesteps += env.num_envs
            callback.update_locals(locals())
            if not callback.on_step():
                return False
            self._update_info_buffer(infos, dones)
            n_steps += 1
            costs = np.array([float(i.get("cost", 0.0)) for i in infos], dtype=np.float32)
            self._track_episode_costs(costs, dones, infos)
            for idx, done in enumerate(dones):
                # timeouts: bootstrap reward and cost with their critics (SB3 issue #633)
                if (
                    done
                    and infos[idx].get("terminal_observation") is not None
                    and infos[idx].get("TimeLimit.truncated", False)
                ):
                    term_obs = infos[idx]["terminal_observation"]
                    t_obs = self.policy.obs_to_tensor(term_obs)[0]
                    with th.no_grad():
                        rewards[idx] += self.gamma * self.policy.predict_values(t_obs)[0].item()
                    costs[idx] += self.cost_gamma * float(self.predict_cost_values(term_obs[None])[0])
            pos = rollout_buffer.pos
            rollout_buffer.costs[pos] = costs
            rollout_buffer.cost_values[pos] = cost_values
            rollout_buffer.add(self._last_obs, actions, rewards, self._last_episode_starts, values, log_probs)
            self._last_obs = new_obs
            self._last_episode_starts = dones
        with th.no_grad():
            values = self.policy.predict_values(obs_as_tensor(new_obs, self.device))
        rollout_buffer.compute_returns_and_advantage(last_values=values, dones=dones)
        rollout_buffer.compute_cost_gae(
            self.predict_cost_values(new_obs), dones, self.cost_gamma, self.cost_gae_lambda
        )
        self._update_lagrange_and_advantage(rollout_buffer)
        callback.update_locals(locals())
        callback.on_rollout_end()
        return True

    def _update_lagrange_and_advantage(self, buf: CostRolloutBuffer) -> None:
        if self._episode_costs:
            self._update_lagrange()
        lam = self.lagrange.lam
        buf.reward_advantages[:] = buf.advantages
        buf.advantages = ((buf.advantages - lam * buf.cost_advantages) / (1.0 + lam)).astype(np.float32)

    def train(self) -> None:
        """PPO's update of actor and reward critic, then the cost critic on its returns."""
        super().train()
        buf = self.rollout_buffer
        obs = th.as_tensor(buf.observations.reshape(-1, *self.observation_space.shape), device=self.device)
        obs = obs.reshape(obs.shape[0], -1).float()
        # buf.observations is already swapped and flattened by get(); costs are not: same order
        target = th.as_tensor(buf.swap_and_flatten(buf.cost_returns).reshape(-1), device=self.device)
        n, losses = obs.shape[0], []
        for _ in range(self.n_epochs):
            perm = th.randperm(n)
            for start in range(0, n, self.batch_size):
                idx = perm[start : start + self.batch_size]
                loss = th.nn.functional.mse_loss(self.cost_critic(obs[idx]).reshape(-1), target[idx])
                self.cost_optimizer.zero_grad()
                loss.backward()
                th.nn.utils.clip_grad_norm_(self.cost_critic.parameters(), self.max_grad_norm)
                self.cost_optimizer.step()
                losses.append(loss.item())
        self.logger.record("train/cost_value_loss", float(np.mean(losses)))
