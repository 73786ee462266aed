"""IQL's policy: the Gaussian actor of behaviour cloning, a state-value network V and twin Q networks with targets."""

from typing import Any

import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import BaseModel, ContinuousCritic
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor, create_mlp
from stable_baselines3.common.type_aliases import Schedule
from torch import nn

from sb3_rlad.bc.policies import GaussianPolicy


class ValueNetwork(BaseModel):
    """
    State-value network V(s): an MLP on the features of the observation.

    :param observation_space: Observation space
    :param action_space: Action space
    :param net_arch: Hidden layer sizes
    :param features_extractor: Network to extract features
    :param features_dim: Number of features
    :param activation_fn: Activation function
    :param normalize_images: Whether to divide images by 255
    """

    features_extractor: BaseFeaturesExtractor

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Box,
        net_arch: list[int],
        features_extractor: BaseFeaturesExtractor,
        features_dim: int,
        activation_fn: type[nn.Module] = nn.ReLU,
        normalize_images: bool = True,
    ):
        super().__init__(
            observation_space, action_space, features_extractor=features_extractor, normalize_images=normalize_images
        )
        self.v_net = nn.Sequential(*create_mlp(features_dim, 1, net_arch, activation_fn))

    def forward(self, obs: th.Tensor) -> th.Tensor:
        """
        :param obs: Shape (batch, obs_dim)
        :return: V(s), shape (batch, 1)
        """
        return self.v_net(self.extract_features(obs, self.features_extractor))


class IQLPolicy(GaussianPolicy):
    """
    Policy of IQL: the Gaussian actor of :class:`~sb3_rlad.bc.policies.GaussianPolicy` (the mean
    ``tanh(mu(s))`` is the deterministic action), a state-value network ``value``, ``n_critics`` Q networks
    ``critic`` and their target ``critic_target``; every network has its own features extractor, and
    ``actor``, ``critic`` and ``value`` their own optimizer.

    :param observation_space: Observation space
    :param action_space: Action space
    :param lr_schedule: Learning rate schedule
    :param n_critics: Number of Q networks (IQL's twin Q: 2)
    :param kwargs: The other arguments of :class:`~sb3_rlad.bc.policies.GaussianPolicy` (``net_arch`` is
        a list for every network or ``dict(pi=..., qf=...)``, ``qf`` being the Q and V networks')
    """

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Box,
        lr_schedule: Schedule,
        n_critics: int = 2,
        **kwargs: Any,
    ):
        self.n_critics = n_critics
        super().__init__(observation_space, action_space, lr_schedule, **kwargs)

    def _build(self, lr_schedule: Schedule) -> None:
        super()._build(lr_schedule)
        critic_kwargs = {**self._critic_kwargs(), "n_critics": self.n_critics, "share_features_extractor": False}
        self.critic = ContinuousCritic(**critic_kwargs, **self._feature_kwargs())
        self.critic_target = ContinuousCritic(**critic_kwargs, **self._feature_kwargs())
        self.critic_target.load_state_dict(self.critic.state_dict())
        self.critic_target.set_training_mode(False)
        self.value = ValueNetwork(**self._critic_kwargs(), **self._feature_kwargs())
        self.critic.optimizer = self.make_optimizer(self.critic, lr_schedule)
        self.value.optimizer = self.make_optimizer(self.value, lr_schedule)

    def _critic_kwargs(self) -> dict[str, Any]:
        """:return: The arguments of the Q and V networks besides the features extractor"""
        return {**self._network_kwargs(), "net_arch": self.critic_arch}

    def _get_constructor_parameters(self) -> dict[str, Any]:
        return {**super()._get_constructor_parameters(), "n_critics": self.n_critics}

    def set_training_mode(self, mode: bool) -> None:
        """
        Put the trained networks in training or evaluation mode (the target stays in evaluation mode).

        :param mode: True for training mode
        """
        self.actor.set_training_mode(mode)
        self.critic.set_training_mode(mode)
        self.value.set_training_mode(mode)
        self.training = mode


MlpPolicy = IQLPolicy
