"""Fitted Q Evaluation: the value of a trained policy, estimated from an offline dataset alone."""

import copy
from collections.abc import Sequence
from typing import Literal

import numpy as np
import torch as th
import torch.nn.functional as F
from gymnasium import spaces
from gymnasium.envs.registration import EnvSpec
from stable_baselines3.common.policies import ContinuousCritic
from stable_baselines3.common.preprocessing import get_flattened_obs_dim
from stable_baselines3.common.torch_layers import FlattenExtractor
from stable_baselines3.common.utils import polyak_update, set_random_seed
from typing_extensions import Self

from sb3_rlad.common.dataset_loading import describe_box, same_box
from sb3_rlad.common.offline import OfflineAlgorithm
from sb3_rlad.common.offline_buffer import DatasetTransforms, OfflineReplayBuffer
from sb3_rlad.common.validation import check_sizes, is_finite_number, is_share, is_whole_number

# Observations the policy acts on at a time when the next actions are computed once for the whole dataset
POLICY_CHUNK = 65_536


class FQE:
    """
    Fitted Q Evaluation (Le et al., 2019, `Batch Policy Learning under Constraints
    <https://arxiv.org/abs/1903.08738>`_): fits ``Q^pi``, the Q-function of a trained model's deterministic
    policy ``pi``, on an offline dataset, without interacting with the environment. Each gradient step regresses
    ``Q(s, a)`` on ``r + gamma (1 - done) Q'(s', pi(s'))`` over a batch of the dataset's transitions, ``Q'`` a target
    copy of ``Q``; :meth:`estimate_return` is then ``Q(s_0, pi(s_0))`` averaged over the dataset's initial states.

    The defaults are those of d3rlpy's ``FQE``: one Q-network (``n_critics=1``) of 2 x 256 ReLU units (SB3's
    ``ContinuousCritic``), Adam at ``1e-4``, batches of 100, ``gamma=0.99``, the target copied every 100 gradient
    steps; with several Q-networks the target takes their minimum and the estimate their mean, as in d3rlpy.

    The Q-networks see what the policy saw in training: the dataset's observations with the model's own dataset
    transforms (its ``predict()`` applies them to the environment's observations), whatever transforms ``dataset``
    was loaded with, and actions in the policy's scaled space [-1, 1]. ``pi(s)`` is the policy's deterministic action
    there, ``predict(deterministic=True)``'s before its rescaling to the environment's bounds, computed once for
    every next observation of the dataset (the policy is fixed). The rewards are the dataset's own, its reward
    transforms undone: the estimate is a discounted return of the environment, in its units.

    :param model: The trained model whose policy is evaluated (its weights are left as they are)
    :param dataset: The transitions to fit on, of the model's environment; default: the model's dataset
    :param gamma: Discount factor of the estimated return, in [0, 1)
    :param learning_rate: Adam's learning rate
    :param batch_size: Transitions per gradient step
    :param n_critics: Number of Q-networks
    :param target_reduction: How the target combines the Q-networks' values: ``"min"`` or ``"mean"``
    :param net_arch: Widths of the Q-networks' hidden layers
    :param target_update_interval: Gradient steps between two updates of the target network
    :param tau: Each target update is ``Q' <- tau Q + (1 - tau) Q'``: 1 copies (d3rlpy's periodic hard update), a
        small ``tau`` with ``target_update_interval=1`` is SB3's soft update
    :param seed: Seeds the Q-networks' initialization and the batch sampling (SB3's ``set_random_seed``)
    """

    def __init__(
        self,
        model: OfflineAlgorithm,
        dataset: OfflineReplayBuffer | None = None,
        *,
        gamma: float = 0.99,
        learning_rate: float = 1e-4,
        batch_size: int = 100,
        n_critics: int = 1,
        target_reduction: Literal["min", "mean"] = "min",
        net_arch: Sequence[int] = (256, 256),
        target_update_interval: int = 100,
        tau: float = 1.0,
        seed: int | None = None,
    ):
        self.dataset = model.dataset if dataset is None else dataset
        observation_space, action_space = _check_spaces(model, self.dataset)
        _check_settings(gamma, learning_rate, target_reduction, tau, self.dataset.transforms)
        check_sizes(
            batch_size=batch_size, n_critics=n_critics, net_arch=net_arch, target_update_interval=target_update_interval
        )
        self.model = model
        self.gamma = gamma
        self.batch_size = batch_size
        self.target_reduction = target_reduction
        self.target_update_interval = target_update_interval
        self.tau = tau
        self.device = model.device
        self.n_updates = 0
        if seed is not None:
            set_random_seed(seed, using_cuda=self.device.type == "cuda")
        self._obs_scale, self._obs_shift = _observation_map(self.dataset.transforms, model.observation_transforms, self.device)
        self._action_low = th.as_tensor(action_space.low, device=self.device)
        self._action_high = th.as_tensor(action_space.high, device=self.device)
        self.critic = _make_critic(observation_space, action_space, list(net_arch), n_critics).to(self.device)
        self.critic_target = copy.deepcopy(self.critic)
        self.critic_target.set_training_mode(False)
        # PyTorch's fused kernels of the same update, faster, where it has them
        self.optimizer = th.optim.Adam(self.critic.parameters(), lr=learning_rate, fused=self.device.type in ("cpu", "cuda"))
        self._next_actions = self.policy_actions(self.dataset.next_observations)

    def policy_observations(self, observations: th.Tensor) -> th.Tensor:
        """
        :param observations: Observations of the dataset, as it holds them (with its own transforms)
        :return: The observations as the evaluated policy saw them in training, on the model's device
        """
        return observations.to(self.device) * self._obs_scale + self._obs_shift

    @th.no_grad()
    def policy_actions(self, observations: th.Tensor) -> th.Tensor:
        """
        :param observations: Observations of the dataset, as it holds them
        :return: The policy's deterministic actions at them, in [-1, 1], shape (n, action_dim), on the model's device
        """
        policy = self.model.policy
        policy.set_training_mode(False)
        low, high = self._action_low, self._action_high
        chunks = []
        for chunk in th.split(observations, POLICY_CHUNK):
            actions = policy._predict(self.policy_observations(chunk), deterministic=True)
            # A policy without tanh squashing acts in the action space's units: clipped and rescaled as the data
            chunks.append(actions if policy.squash_output else 2.0 * (actions.clamp(low, high) - low) / (high - low) - 1.0)
        return th.cat(chunks)

    def fit(self, n_steps: int) -> Self:
        """
        Fit the Q-networks for ``n_steps`` more gradient steps (a second call continues the fit).

        :param n_steps: Number of gradient steps, a whole number >= 1
        :return: This FQE
        """
        if not is_whole_number(n_steps, 1):
            raise ValueError(f"FQE.fit(): n_steps must be a whole number of gradient steps >= 1, got {n_steps!r}")
        self.critic.set_training_mode(True)
        for _ in range(n_steps):
            self._gradient_step()
        return self

    def _gradient_step(self) -> None:
        indices = th.randint(self.dataset.buffer_size, (self.batch_size,), device=self.dataset.device)
        batch = self.dataset._get_samples(indices)
        transforms = self.dataset.transforms
        rewards = (batch.rewards.to(self.device) - transforms.reward_bias) / transforms.reward_scale
        next_observations = self.policy_observations(batch.next_observations)
        with th.no_grad():
            next_q = th.cat(self.critic_target(next_observations, self._next_actions[indices.to(self.device)]), dim=1)
            if self.target_reduction == "min":
                next_value = next_q.min(dim=1, keepdim=True).values
            else:
                next_value = next_q.mean(dim=1, keepdim=True)
            targets = rewards + self.gamma * (1.0 - batch.dones.to(self.device)) * next_value
        q_values = self.critic(self.policy_observations(batch.observations), batch.actions.to(self.device))
        # d3rlpy's ensemble loss: the sum over the Q-networks of each one's mean squared TD error
        loss = th.stack([F.mse_loss(q, targets) for q in q_values]).sum()
        self.optimizer.zero_grad()
        loss.backward()
        self.optimizer.step()
        self.n_updates += 1
        if self.n_updates % self.target_update_interval == 0:
            polyak_update(self.critic.parameters(), self.critic_target.parameters(), self.tau)

    @th.no_grad()
    def initial_state_values(self) -> np.ndarray:
        """
        :return: ``Q(s_0, pi(s_0))`` at the first observation of each of the dataset's episodes (the mean over the
            Q-networks), a discounted return in the environment's reward units, shape (n_episodes,)
        """
        observations = self.dataset.observations[episode_starts(self.dataset)]
        actions = self.policy_actions(observations)
        values = th.cat(self.critic(self.policy_observations(observations), actions), dim=1).mean(dim=1)
        return values.cpu().numpy().astype(np.float64)

    def estimate_return(self) -> float:
        """
        :return: The estimated expected discounted return of the policy, ``E_{s_0 ~ D} Q(s_0, pi(s_0))`` over the
            dataset's initial states (what d3rlpy's ``InitialStateValueEstimationEvaluator`` reports)
        """
        return float(self.initial_state_values().mean())

    def estimate_normalized_score(self, horizon: int | None = None) -> float:
        """
        The estimate as a D4RL normalized score: that of an undiscounted ``horizon``-step episode whose every reward
        is the policy's discounted mean reward ``(1 - gamma) V``, ``normalized_score(horizon (1 - gamma) V)`` with
        ``V`` :meth:`estimate_return`. It is the policy's true score when its reward per step is constant over an
        episode of the whole horizon; otherwise it is an affine function of ``V``, increasing, so that it ranks
        policies as ``V`` does.

        :param horizon: Episode length; default: the time limit of the dataset's env (its spec's
            ``max_episode_steps``), else the dataset's longest episode
        :return: The normalized score (x100), by the dataset's reference scores
        """
        if horizon is not None and not is_whole_number(horizon, 1):
            raise ValueError(f"horizon must be a whole number of steps >= 1, got {horizon!r}")
        steps = time_limit(self.dataset) if horizon is None else horizon
        return float(self.dataset.normalized_score(steps * (1.0 - self.gamma) * self.estimate_return()))


def episode_starts(buffer: OfflineReplayBuffer) -> th.Tensor:
    """:return: The row of the first transition of each of the buffer's episodes, shape (n_episodes,)"""
    lengths = buffer.stats.episode_lengths
    return th.as_tensor(np.cumsum(lengths) - lengths, device=buffer.device)


def time_limit(buffer: OfflineReplayBuffer) -> int:
    """:return: The ``max_episode_steps`` of the buffer's env spec, else the length of its longest episode"""
    spec = buffer.env_spec
    limit = spec.max_episode_steps if isinstance(spec, EnvSpec) else None
    return int(limit) if limit is not None else int(buffer.stats.episode_lengths.max())


def _check_spaces(model: OfflineAlgorithm, buffer: OfflineReplayBuffer) -> tuple[spaces.Box, spaces.Box]:
    """:return: The model's observation and action spaces, refused when the dataset's differ (naming both)"""
    obs_space, action_space = model.observation_space, model.action_space
    if not isinstance(obs_space, spaces.Box) or not isinstance(action_space, spaces.Box):
        raise ValueError(
            f"FQE evaluates policies of Box spaces, not a {type(model).__name__} of {obs_space} and {action_space}"
        )
    if obs_space.shape != buffer.obs_shape or not same_box(action_space, buffer.action_space):
        raise ValueError(
            f"FQE: the {type(model).__name__} has observations of shape {obs_space.shape} and actions "
            f"{describe_box(action_space)} but dataset {buffer.dataset_name} has observations of shape "
            f"{buffer.obs_shape} and actions {describe_box(buffer.action_space)}"
        )
    return obs_space, action_space


def _check_settings(
    gamma: float, learning_rate: float, target_reduction: str, tau: float, transforms: DatasetTransforms
) -> None:
    if not (is_finite_number(gamma) and 0 <= gamma < 1):
        raise ValueError(f"gamma must be a number in [0, 1), got {gamma!r}")
    if not (is_finite_number(learning_rate) and learning_rate > 0):
        raise ValueError(f"learning_rate must be a positive number, got {learning_rate!r}")
    if target_reduction not in ("min", "mean"):
        raise ValueError(f"target_reduction must be 'min' or 'mean', got {target_reduction!r}")
    if not is_share(tau, zero_allowed=False):
        raise ValueError(f"tau must be a number in (0, 1], got {tau!r}")
    if transforms.reward_scale == 0:
        raise ValueError("The dataset's rewards were scaled by 0: FQE cannot recover the environment's rewards")


def _observation_map(data: DatasetTransforms, policy: DatasetTransforms, device: th.device) -> tuple[th.Tensor, th.Tensor]:
    """
    :return: ``scale, shift`` that map the dataset's stored observations to the policy's,
        ``obs * scale + shift``: the dataset's standardization undone, the policy's applied (1 and 0 exactly when
        the two are the same)
    """
    data_mean, data_std = _standardization(data)
    policy_mean, policy_std = _standardization(policy)
    scale, shift = data_std / policy_std, (data_mean - policy_mean) / policy_std
    return th.as_tensor(scale, dtype=th.float32, device=device), th.as_tensor(shift, dtype=th.float32, device=device)


def _standardization(transforms: DatasetTransforms) -> tuple[np.ndarray, np.ndarray]:
    """:return: The mean and std that standardize the observations, in float64 (0 and 1: none)"""
    if transforms.obs_mean is None or transforms.obs_std is None:
        return np.zeros(1), np.ones(1)
    return transforms.obs_mean.astype(np.float64), transforms.obs_std.astype(np.float64)


def _make_critic(
    observation_space: spaces.Box, action_space: spaces.Box, net_arch: list[int], n_critics: int
) -> ContinuousCritic:
    return ContinuousCritic(
        observation_space,
        action_space,
        net_arch=net_arch,
        features_extractor=FlattenExtractor(observation_space),
        features_dim=get_flattened_obs_dim(observation_space),
        n_critics=n_critics,
        share_features_extractor=False,
    )
