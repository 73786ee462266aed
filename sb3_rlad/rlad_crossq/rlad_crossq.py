from typing import Any, TypeVar

from sb3_rlad.crossq import OfflineCrossQ
from sb3_rlad.rlad import RLADMixin

SelfRLADCrossQ = TypeVar("SelfRLADCrossQ", bound="RLADCrossQ")


class RLADCrossQ(RLADMixin, OfflineCrossQ):
    """
    CrossQ trained offline with an anomaly detector's score (RLAD): loss weights, an actor penalty and a target
    penalty (see :class:`~sb3_rlad.rlad.RLADMixin`).

    Paper: "Mitigating overestimation in offline reinforcement learning with anomaly detection" (RLAD);
    CrossQ: https://openreview.net/forum?id=PczQtTsTIX. Every gradient step scores the (s', a') of CrossQ's joint
    forward pass with the detector and weights the critic loss ``1/2 sum_j mean_b[w_b (Q_j(s_b, a_b) - y_b)^2]``;
    every ``policy_delay`` steps the actor loss ``mean_b[w_b (alpha log pi(a~_b|s_b) - min_j Q_j(s_b, a~_b))]`` is
    weighted too, and the entropy coefficient is updated exactly as in sb3-contrib's CrossQ. With
    ``weight_fn="none"`` and no penalty it is :class:`~sb3_rlad.crossq.OfflineCrossQ`, parameter for parameter.

    :param policy: The policy model to use (MlpPolicy)
    :param env: The environment (or its id); default: the dataset's own env (spaces and evaluation only)
    :param dataset: An ``OfflineReplayBuffer`` or Minari dataset id(s)
    :param kwargs: The RLAD arguments (:class:`~sb3_rlad.rlad.RLADMixin`) and
        :class:`~sb3_rlad.crossq.OfflineCrossQ`'s
    """

    def learn(
        self: SelfRLADCrossQ,
        total_timesteps: int,
        callback: Any = None,
        log_interval: int = 1000,
        tb_log_name: str = "RLADCrossQ",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfRLADCrossQ:
        return super().learn(total_timesteps, callback, log_interval, tb_log_name, reset_num_timesteps, progress_bar)
