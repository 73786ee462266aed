"""BEAR's policy: SB3's SAC actor and critic ensemble, plus a conditional VAE of the behaviour policy."""

from typing import Any

import torch as th
import torch.nn.functional as F
from gymnasium import spaces
from stable_baselines3.common.torch_layers import create_mlp
from stable_baselines3.common.type_aliases import PyTorchObs, Schedule
from stable_baselines3.sac.policies import SACPolicy
from torch import nn

# The VAE's latent log standard deviation is clipped to this range, and prior samples to +-LATENT_CLIP
# (BCQ's VAE as used by BEAR: aviralkumar2907/BEAR algos.py, d3rlpy models/torch/imitators.py)
LOG_STD_RANGE = (-4.0, 15.0)
LATENT_CLIP = 0.5


class BehaviourVAE(nn.Module):
    """
    Conditional VAE of the behaviour policy's a|s (BCQ, Fujimoto et al. 2019): an encoder q(z|s, a), a decoder
    a = tanh(d(s, z)), trained on ``mse(a_hat, a) + kl_weight * KL(q(z|s, a) || N(0, I))`` with the KL averaged
    over the batch and the latent dimensions, as in the BEAR references.

    :param obs_dim: Dimension of the (flattened) observations
    :param action_dim: Dimension of the actions (in [-1, 1])
    :param net_arch: Hidden layer sizes of the encoder and of the decoder
    :param latent_dim: Dimension of z
    :param activation_fn: Activation of the hidden layers
    """

    optimizer: th.optim.Optimizer  # set by BEARPolicy

    def __init__(
        self, obs_dim: int, action_dim: int, net_arch: list[int], latent_dim: int, activation_fn: type[nn.Module] = nn.ReLU
    ):
        super().__init__()
        self.latent_dim = latent_dim
        self.encoder = nn.Sequential(*create_mlp(obs_dim + action_dim, 2 * latent_dim, net_arch, activation_fn))
        self.decoder = nn.Sequential(*create_mlp(obs_dim + latent_dim, action_dim, net_arch, activation_fn))

    def decode_raw(self, observations: th.Tensor, latent: th.Tensor) -> th.Tensor:
        """
        :param observations: Shape (batch, obs_dim), or (batch, n, obs_dim) with ``latent`` of shape (batch, n, latent_dim)
        :param latent: z, same leading shape
        :return: The decoder's actions before the tanh
        """
        return self.decoder(th.cat([observations, latent], dim=-1))

    def sample_raw(self, observations: th.Tensor, n_samples: int, noise: th.Tensor | None = None) -> th.Tensor:
        """
        :param observations: Shape (batch, obs_dim)
        :param n_samples: Actions to draw per observation
        :param noise: The standard normal draws of z, shape (batch, n_samples, latent_dim); None: drawn here
        :return: Pre-tanh behaviour actions of shape (batch, n_samples, action_dim), from z ~ N(0, I) clipped to
            +-0.5 as in the references
        """
        observations = observations.flatten(1).unsqueeze(1).expand(-1, n_samples, -1)
        if noise is None:
            noise = th.randn(*observations.shape[:2], self.latent_dim, device=observations.device)
        return self.decode_raw(observations, noise.clamp(-LATENT_CLIP, LATENT_CLIP))

    def loss(self, observations: th.Tensor, actions: th.Tensor, kl_weight: float, noise: th.Tensor | None = None) -> th.Tensor:
        """
        :param observations: Shape (batch, obs_dim)
        :param actions: The dataset's actions, shape (batch, action_dim)
        :param kl_weight: Weight of the KL term
        :param noise: The standard normal draws of the reparametrized latent, shape (batch, latent_dim); None: drawn here
        :return: The VAE loss of the batch
        """
        observations = observations.flatten(1)
        mean, log_std = self.encoder(th.cat([observations, actions], dim=1)).chunk(2, dim=1)
        log_std = log_std.clamp(*LOG_STD_RANGE)
        latent = mean + log_std.exp() * (th.randn_like(mean) if noise is None else noise)
        reconstruction = th.tanh(self.decode_raw(observations, latent))
        kl = 0.5 * (mean**2 + (2 * log_std).exp() - 2 * log_std - 1).mean()
        return F.mse_loss(reconstruction, actions) + kl_weight * kl


class BEARPolicy(SACPolicy):
    """
    SAC's policy (squashed Gaussian actor, ``n_critics`` Q-networks and their targets) with BEAR's behaviour VAE,
    whose optimizer is ``vae.optimizer``. ``predict(deterministic=True)`` is BEAR's evaluation action: the
    policy samples ``n_eval_samples`` actions and the one with the largest Q_1 is taken (aviralkumar2907/BEAR
    ``select_action``, d3rlpy ``predict_best_action``); ``deterministic=False`` is one sample of the policy.

    :param observation_space: Observation space (a Box: MLP networks)
    :param action_space: Action space
    :param lr_schedule: Learning rate schedule (the VAE's rate is then set by the algorithm)
    :param vae_net_arch: Hidden layers of the VAE's encoder and decoder
    :param vae_latent_dim: Dimension of the VAE's latent space; None: twice the action dimension (the references)
    :param n_eval_samples: Actions sampled per observation by ``predict(deterministic=True)``
    :param kwargs: SACPolicy's arguments (net_arch, activation_fn, n_critics, optimizer_class, ...)
    """

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Box,
        lr_schedule: Schedule,
        *,
        vae_net_arch: list[int] | None = None,
        vae_latent_dim: int | None = None,
        n_eval_samples: int = 100,
        **kwargs: Any,
    ):
        if not isinstance(observation_space, spaces.Box) or not isinstance(action_space, spaces.Box):
            raise ValueError("BEARPolicy needs Box observation and action spaces")
        if n_eval_samples < 1:
            raise ValueError(f"n_eval_samples must be at least 1, got {n_eval_samples}")
        # Read by _build(), which SACPolicy.__init__ calls
        self.vae_net_arch = [750, 750] if vae_net_arch is None else list(vae_net_arch)
        self.vae_latent_dim = 2 * int(action_space.shape[0]) if vae_latent_dim is None else vae_latent_dim
        self.n_eval_samples = n_eval_samples
        super().__init__(observation_space, action_space, lr_schedule, **kwargs)

    def _build(self, lr_schedule: Schedule) -> None:
        super()._build(lr_schedule)
        obs_dim = int(spaces.flatdim(self.observation_space))
        action_dim = int(self.action_space.shape[0])  # type: ignore[index]
        self.vae = BehaviourVAE(obs_dim, action_dim, self.vae_net_arch, self.vae_latent_dim).to(self.device)
        self.vae.optimizer = self.optimizer_class(
            self.vae.parameters(),
            lr=lr_schedule(1),  # type: ignore[call-arg]
            **self.optimizer_kwargs,
        )

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(vae_net_arch=self.vae_net_arch, vae_latent_dim=self.vae_latent_dim, n_eval_samples=self.n_eval_samples)
        return data

    def _predict(self, observation: PyTorchObs, deterministic: bool = False) -> th.Tensor:
        if not deterministic:
            return self.actor(observation, deterministic=False)
        assert isinstance(observation, th.Tensor)
        batch_size, n_samples = observation.shape[0], self.n_eval_samples
        repeated = observation.repeat_interleave(n_samples, dim=0)
        actions = self.actor(repeated, deterministic=False)
        q_values = self.critic.q1_forward(repeated, actions).view(batch_size, n_samples)
        best = q_values.argmax(dim=1)
        return actions.view(batch_size, n_samples, -1)[th.arange(batch_size, device=actions.device), best]

    def set_training_mode(self, mode: bool) -> None:
        super().set_training_mode(mode)
        self.vae.train(mode)


MlpPolicy = BEARPolicy
