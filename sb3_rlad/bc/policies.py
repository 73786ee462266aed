"""Actor-only policies of behaviour cloning: a deterministic tanh MLP, or a Gaussian with a tanh mean."""

import math
from typing import Any, ClassVar

import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor, FlattenExtractor, get_actor_critic_arch
from stable_baselines3.common.type_aliases import PyTorchObs, Schedule
from stable_baselines3.td3.policies import Actor as TD3Actor
from torch import nn

# log sqrt(2 pi), the constant of the Gaussian log-density
_LOG_SQRT_2PI = 0.5 * math.log(2 * math.pi)


class DeterministicActor(TD3Actor):
    """
    TD3's actor (an MLP with a tanh output), with the per-sample loss of deterministic behaviour cloning.
    Arguments as SB3's TD3 ``Actor``.
    """

    def cloning_loss(self, observations: th.Tensor, actions: th.Tensor) -> th.Tensor:
        """
        :param observations: Shape (batch, obs_dim)
        :param actions: The dataset's actions in [-1, 1], shape (batch, action_dim)
        :return: Squared error of ``pi(s)`` to the action, averaged over the action dimensions, shape (batch, 1)
        """
        return ((self(observations) - actions) ** 2).mean(dim=1, keepdim=True)


class GaussianActor(TD3Actor):
    """
    Gaussian policy ``N(tanh(mu(s)), diag(std^2))`` whose log std is a learned parameter, the same in every
    state and clamped to ``[log_std_min, log_std_max]`` (the policy of IQL's authors' code and of CORL's
    and d3rlpy's IQL). The deterministic action is the mean ``tanh(mu(s))``; a sampled action is clipped to [-1, 1].

    :param observation_space: Observation space
    :param action_space: Action space
    :param net_arch: Hidden layer sizes of the mean's MLP
    :param features_extractor: Network to extract features
    :param features_dim: Number of features
    :param activation_fn: Activation function
    :param normalize_images: Whether to divide images by 255
    :param log_std_init: Initial log standard deviation
    :param log_std_min: Lower bound of the log standard deviation
    :param log_std_max: Upper bound of the log standard deviation
    """

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Box,
        net_arch: list[int],
        features_extractor: nn.Module,
        features_dim: int,
        activation_fn: type[nn.Module] = nn.ReLU,
        normalize_images: bool = True,
        log_std_init: float = 0.0,
        log_std_min: float = -5.0,
        log_std_max: float = 2.0,
    ):
        if not log_std_min <= log_std_init <= log_std_max:
            bounds = f"[log_std_min, log_std_max] = [{log_std_min}, {log_std_max}]"
            raise ValueError(f"log_std_init={log_std_init} is outside {bounds}")
        super().__init__(
            observation_space, action_space, net_arch, features_extractor, features_dim, activation_fn, normalize_images
        )
        self.log_std_init = log_std_init
        self.log_std_min = log_std_min
        self.log_std_max = log_std_max
        self.log_std = nn.Parameter(th.full((self.action_space.shape[0],), log_std_init))  # type: ignore[index]

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(log_std_init=self.log_std_init, log_std_min=self.log_std_min, log_std_max=self.log_std_max)
        return data

    def clamped_log_std(self) -> th.Tensor:
        """:return: The log standard deviation, within its bounds, shape (action_dim,)"""
        return self.log_std.clamp(self.log_std_min, self.log_std_max)

    def forward(self, obs: th.Tensor, deterministic: bool = False) -> th.Tensor:
        mean = super().forward(obs)
        if deterministic:
            return mean
        return (mean + th.randn_like(mean) * self.clamped_log_std().exp()).clamp(-1, 1)

    def _predict(self, observation: PyTorchObs, deterministic: bool = False) -> th.Tensor:
        return self(observation, deterministic)

    def cloning_loss(self, observations: th.Tensor, actions: th.Tensor) -> th.Tensor:
        """
        :param observations: Shape (batch, obs_dim)
        :param actions: The dataset's actions in [-1, 1], shape (batch, action_dim)
        :return: Negative log-likelihood ``-log pi(a|s)`` of the actions (summed over dimensions), shape (batch, 1)
        """
        log_std = self.clamped_log_std()
        z = (actions - super().forward(observations)) * th.exp(-log_std)
        return (0.5 * z**2 + log_std + _LOG_SQRT_2PI).sum(dim=1, keepdim=True)


class ActorPolicy(BasePolicy):
    """
    A policy that is an actor only (no critic): the policy of behaviour cloning, and the base of IQL's.
    Subclasses choose the actor with ``actor_class``.

    :param observation_space: Observation space
    :param action_space: Action space
    :param lr_schedule: Learning rate schedule (its value at the start sets the optimizers' learning rate)
    :param net_arch: Hidden layer sizes, or ``dict(pi=..., qf=...)`` (``qf``: the critics of a subclass)
    :param activation_fn: Activation function
    :param features_extractor_class: Features extractor to use (one per network)
    :param features_extractor_kwargs: Keyword arguments of the features extractor
    :param normalize_images: Whether to divide images by 255
    :param optimizer_class: The optimizer to use, ``th.optim.Adam`` by default
    :param optimizer_kwargs: Additional keyword arguments of the optimizer, excluding the learning rate
    """

    actor_class: ClassVar[type[DeterministicActor | GaussianActor]]
    actor: DeterministicActor | GaussianActor

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Box,
        lr_schedule: Schedule,
        net_arch: list[int] | dict[str, list[int]] | None = None,
        activation_fn: type[nn.Module] = nn.ReLU,
        features_extractor_class: type[BaseFeaturesExtractor] = FlattenExtractor,
        features_extractor_kwargs: dict[str, Any] | None = None,
        normalize_images: bool = True,
        optimizer_class: type[th.optim.Optimizer] = th.optim.Adam,
        optimizer_kwargs: dict[str, Any] | None = None,
    ):
        super().__init__(
            observation_space,
            action_space,
            features_extractor_class,
            features_extractor_kwargs,
            optimizer_class=optimizer_class,
            optimizer_kwargs=optimizer_kwargs,
            squash_output=True,
            normalize_images=normalize_images,
        )
        self.net_arch = [256, 256] if net_arch is None else net_arch
        self.actor_arch, self.critic_arch = get_actor_critic_arch(self.net_arch)
        self.activation_fn = activation_fn
        self._build(lr_schedule)

    def _build(self, lr_schedule: Schedule) -> None:
        self.actor = self.actor_class(**self._actor_kwargs(), **self._feature_kwargs())
        self.actor.optimizer = self.make_optimizer(self.actor, lr_schedule)

    def _network_kwargs(self) -> dict[str, Any]:
        """:return: The arguments every network of the policy shares"""
        return {
            "observation_space": self.observation_space,
            "action_space": self.action_space,
            "activation_fn": self.activation_fn,
            "normalize_images": self.normalize_images,
        }

    def _actor_kwargs(self) -> dict[str, Any]:
        """:return: The arguments of ``actor_class`` besides the features extractor"""
        return {**self._network_kwargs(), "net_arch": self.actor_arch}

    def _feature_kwargs(self) -> dict[str, Any]:
        """:return: A new features extractor and its output size, for one network"""
        features_extractor = self.make_features_extractor()
        return {"features_extractor": features_extractor, "features_dim": features_extractor.features_dim}

    def make_optimizer(self, network: nn.Module, lr_schedule: Schedule) -> th.optim.Optimizer:
        """
        :param network: One of the policy's networks
        :param lr_schedule: The learning rate schedule
        :return: Its optimizer, at the schedule's initial learning rate
        """
        return self.optimizer_class(network.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs)  # type: ignore[call-arg]

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(
            net_arch=self.net_arch,
            activation_fn=self.activation_fn,
            lr_schedule=self._dummy_schedule,  # dummy lr schedule, not needed for loading the policy alone
            optimizer_class=self.optimizer_class,
            optimizer_kwargs=self.optimizer_kwargs,
            features_extractor_class=self.features_extractor_class,
            features_extractor_kwargs=self.features_extractor_kwargs,
        )
        return data

    def forward(self, obs: PyTorchObs, deterministic: bool = False) -> th.Tensor:
        return self._predict(obs, deterministic=deterministic)

    def _predict(self, observation: PyTorchObs, deterministic: bool = False) -> th.Tensor:
        return self.actor._predict(observation, deterministic)


class DeterministicPolicy(ActorPolicy):
    """An actor-only policy with TD3's deterministic tanh-MLP actor. Arguments as :class:`ActorPolicy`."""

    actor_class = DeterministicActor


class GaussianPolicy(ActorPolicy):
    """
    An actor-only policy with a :class:`GaussianActor`.

    :param observation_space: Observation space
    :param action_space: Action space
    :param lr_schedule: Learning rate schedule
    :param log_std_init: Initial log standard deviation of the actor
    :param log_std_min: Lower bound of the log standard deviation (-5 as in IQL's authors' code and d3rlpy)
    :param log_std_max: Upper bound of the log standard deviation
    :param kwargs: The other arguments of :class:`ActorPolicy`
    """

    actor_class = GaussianActor
    actor: GaussianActor

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Box,
        lr_schedule: Schedule,
        log_std_init: float = 0.0,
        log_std_min: float = -5.0,
        log_std_max: float = 2.0,
        **kwargs: Any,
    ):
        self.log_std_init = log_std_init
        self.log_std_min = log_std_min
        self.log_std_max = log_std_max
        super().__init__(observation_space, action_space, lr_schedule, **kwargs)

    def _actor_kwargs(self) -> dict[str, Any]:
        return {
            **super()._actor_kwargs(),
            "log_std_init": self.log_std_init,
            "log_std_min": self.log_std_min,
            "log_std_max": self.log_std_max,
        }

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(log_std_init=self.log_std_init, log_std_min=self.log_std_min, log_std_max=self.log_std_max)
        return data
