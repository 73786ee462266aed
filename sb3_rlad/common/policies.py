"""Policies whose critics normalize each hidden layer (LayerNorm after the activation), for the TD3 and SAC hosts."""

from typing import Any

import torch as th
from stable_baselines3.common.policies import ContinuousCritic
from stable_baselines3.common.preprocessing import get_action_dim
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from stable_baselines3.sac.policies import SACPolicy
from stable_baselines3.td3.policies import TD3Policy
from torch import nn


class LayerNormCritic(ContinuousCritic):
    """
    SB3's ``ContinuousCritic`` whose Q-networks apply ``Linear -> activation -> LayerNorm`` in each hidden layer
    (the order of CORL's and d3rlpy's ReBRAC critics).

    :param kwargs: ``ContinuousCritic``'s arguments
    """

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        input_dim = kwargs["features_dim"] + get_action_dim(self.action_space)
        self.q_networks = []
        for index in range(self.n_critics):
            q_net = _layer_norm_mlp(input_dim, kwargs["net_arch"], kwargs.get("activation_fn", nn.ReLU))
            self.add_module(f"qf{index}", q_net)
            self.q_networks.append(q_net)


def _layer_norm_mlp(input_dim: int, net_arch: list[int], activation_fn: type[nn.Module]) -> nn.Sequential:
    """:return: An MLP to one output with ``Linear, activation, LayerNorm`` per hidden layer"""
    layers: list[nn.Module] = []
    for width in net_arch:
        layers += [nn.Linear(input_dim, width), activation_fn(), nn.LayerNorm(width)]
        input_dim = width
    return nn.Sequential(*layers, nn.Linear(input_dim, 1))


class LayerNormCriticMixin:
    """
    Makes an SB3 actor-critic policy's critics :class:`LayerNormCritic` (its ``make_critic``).

    :param critic_layer_norm: LayerNorm in the critics' hidden layers (False: SB3's ``ContinuousCritic``)
    :param args: The policy's positional arguments
    :param kwargs: The policy's keyword arguments
    """

    critic_kwargs: dict[str, Any]
    device: th.device

    def __init__(self, *args: Any, critic_layer_norm: bool = True, **kwargs: Any) -> None:
        # Read by make_critic(), which the policy's constructor calls
        self.critic_layer_norm = critic_layer_norm
        super().__init__(*args, **kwargs)

    def make_critic(self, features_extractor: BaseFeaturesExtractor | None = None) -> ContinuousCritic:
        if not self.critic_layer_norm:
            return super().make_critic(features_extractor)  # type: ignore[misc]
        critic_kwargs = self._update_features_extractor(self.critic_kwargs, features_extractor)  # type: ignore[attr-defined]
        return LayerNormCritic(**critic_kwargs).to(self.device)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        return {**super()._get_constructor_parameters(), "critic_layer_norm": self.critic_layer_norm}  # type: ignore[misc]


class LayerNormTD3Policy(LayerNormCriticMixin, TD3Policy):
    """SB3's ``TD3Policy`` with :class:`LayerNormCritic` critics (``critic_layer_norm=False``: SB3's own)."""


class LayerNormSACPolicy(LayerNormCriticMixin, SACPolicy):
    """SB3's ``SACPolicy`` with :class:`LayerNormCritic` critics (``critic_layer_norm=False``: SB3's own)."""
