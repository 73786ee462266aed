"""TD3+BC (Fujimoto & Gu 2021): TD3 on the offline loop with a behaviour-cloning term in the actor loss."""

from typing import Any, TypeVar

import torch as th
import torch.nn.functional as F
from stable_baselines3.common.type_aliases import ReplayBufferSamples, Schedule

from sb3_rlad.common.offline import DatasetLike
from sb3_rlad.common.offline_buffer import OfflineReplayBuffer
from sb3_rlad.common.update_terms import UpdateTerms
from sb3_rlad.td3 import OfflineTD3

SelfTD3BC = TypeVar("SelfTD3BC", bound="TD3BC")


class TD3BC(OfflineTD3):
    """
    TD3+BC: "A Minimalist Approach to Offline Reinforcement Learning" (Fujimoto & Gu 2021,
    https://arxiv.org/abs/2106.06860).

    TD3 trained offline (the critic update, target policy smoothing, delayed actor and target updates are
    :class:`~sb3_rlad.td3.OfflineTD3`'s, i.e. SB3's TD3), with the actor loss
    ``-lambda * mean_b Q_1(s_b, pi(s_b)) + mean_b (pi(s_b) - a_b)^2``, ``lambda = alpha / mean_b |Q_1(s_b, pi(s_b))|``
    (detached). The squared error is ``F.mse_loss``, the mean over the batch and the action dimensions, as in
    the authors' code (github.com/sfujim/TD3_BC; the paper's formula sums the dimensions).

    Observation normalization (the paper's section 5) is a dataset transform: load the dataset with
    ``OfflineReplayBuffer.from_minari(id, normalize_observations=True)`` (``dataset_kwargs`` of
    ``zoo_configs/td3_bc.yml``); a dataset given here as Minari id(s) is loaded with it. The evaluation env
    built from the dataset applies the same normalization.

    Defaults are the paper's (Table 3, D4RL MuJoCo): alpha 2.5, Adam learning rate 3e-4 (actor and critic),
    batch 256, 256x256 MLPs, gamma 0.99, tau 0.005, policy_delay 2, target noise 0.2 clipped at 0.5.

    :param policy: The policy model to use (MlpPolicy, ...)
    :param env: The environment (or its id); default: the dataset's own env (spaces and evaluation only)
    :param dataset: An ``OfflineReplayBuffer`` (normalized observations: see above) or Minari dataset id(s)
    :param alpha: The BC trade-off alpha (large: TD3, towards 0: behaviour cloning)
    :param kwargs: TD3's other arguments (seed, device, verbose, tensorboard_log, ...)
    """

    def __init__(
        self,
        policy: Any,
        env: Any = None,
        *,
        dataset: DatasetLike | None = None,
        alpha: float = 2.5,
        learning_rate: float | Schedule = 3e-4,
        batch_size: int = 256,
        tau: float = 0.005,
        gamma: float = 0.99,
        policy_delay: int = 2,
        target_policy_noise: float = 0.2,
        target_noise_clip: float = 0.5,
        policy_kwargs: dict[str, Any] | None = None,
        **kwargs: Any,
    ):
        if dataset is not None and not isinstance(dataset, OfflineReplayBuffer):
            dataset = OfflineReplayBuffer.from_minari(dataset, kwargs.get("device", "auto"), normalize_observations=True)
        self.alpha = alpha
        super().__init__(
            policy,
            env,
            dataset=dataset,
            learning_rate=learning_rate,
            batch_size=batch_size,
            tau=tau,
            gamma=gamma,
            policy_delay=policy_delay,
            target_policy_noise=target_policy_noise,
            target_noise_clip=target_noise_clip,
            policy_kwargs={"net_arch": [256, 256]} if policy_kwargs is None else policy_kwargs,
            **kwargs,
        )

    def _actor_loss(self, data: ReplayBufferSamples, terms: UpdateTerms | None, weights: th.Tensor | None) -> th.Tensor:
        """:return: TD3+BC's actor loss on the batch (``terms`` is None: TD3+BC has none)"""
        actions_pi = self.actor(data.observations)
        q1_pi = self.critic.q1_forward(data.observations, actions_pi)
        lmbda = self.alpha / q1_pi.abs().mean().detach()
        return -lmbda * q1_pi.mean() + F.mse_loss(actions_pi, data.actions)

    def learn(
        self: SelfTD3BC,
        total_timesteps: int,
        callback: Any = None,
        log_interval: int = 1000,
        tb_log_name: str = "TD3BC",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfTD3BC:
        return super().learn(total_timesteps, callback, log_interval, tb_log_name, reset_num_timesteps, progress_bar)
