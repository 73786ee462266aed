from typing import Any, ClassVar, TypeVar

from stable_baselines3 import SAC
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.sac.policies import CnnPolicy, MlpPolicy, MultiInputPolicy

from sb3_rlad.common.policies import LayerNormSACPolicy
from sb3_rlad.common.soft_actor_critic import SoftActorCritic

SelfOfflineSAC = TypeVar("SelfOfflineSAC", bound="OfflineSAC")


class OfflineSAC(SoftActorCritic, SAC):
    """
    Soft Actor-Critic (https://arxiv.org/abs/1801.01290) trained purely offline: SB3's SAC update on batches of
    the dataset, parameter for parameter (with ``fused_optimizers=False``, bit for bit; the fused optimizers
    are equal within float rounding). The update is :class:`~sb3_rlad.common.soft_actor_critic.SoftActorCritic`'s
    (its hooks are SAC's own), compiled with ``compile_update``.

    :param policy: The policy model to use (MlpPolicy, CnnPolicy, ..., LayerNormMlpPolicy: LayerNorm in the critics)
    :param env: The environment (or its id); default: the dataset's own env (spaces and evaluation only)
    :param dataset: An ``OfflineReplayBuffer`` or Minari dataset id(s)
    :param kwargs: SAC's arguments (learning_rate, batch_size, tau, gamma, ent_coef, target_update_interval,
        target_entropy, policy_kwargs, seed, device, verbose, tensorboard_log, ...) and ``OfflineAlgorithm``'s
        (max_abs_q, divergence_check_interval, fused_optimizers, compile_update: ``True``, ``False`` or
        ``"auto"``, see :class:`~sb3_rlad.common.offline.OfflineAlgorithm`)
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {
        "MlpPolicy": MlpPolicy,
        "CnnPolicy": CnnPolicy,
        "MultiInputPolicy": MultiInputPolicy,
        "LayerNormMlpPolicy": LayerNormSACPolicy,
    }

    def learn(
        self: SelfOfflineSAC,
        total_timesteps: int,
        callback: Any = None,
        log_interval: int = 1000,
        tb_log_name: str = "SAC",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfOfflineSAC:
        return super().learn(total_timesteps, callback, log_interval, tb_log_name, reset_num_timesteps, progress_bar)
