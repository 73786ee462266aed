from typing import Any, TypeVar

from sb3_rlad.rlad import RLADMixin
from sb3_rlad.sac import OfflineSAC

SelfRLADSAC = TypeVar("SelfRLADSAC", bound="RLADSAC")


class RLADSAC(RLADMixin, OfflineSAC):
    """
    Soft Actor-Critic trained offline with an anomaly detector's score (RLAD): loss weights, an actor penalty
    and a target penalty (see :class:`~sb3_rlad.rlad.RLADMixin`).

    Paper: "Mitigating overestimation in offline reinforcement learning with anomaly detection" (RLAD);
    SAC: https://arxiv.org/abs/1801.01290. Every gradient step draws a' ~ pi(s') for the target,
    scores (s', a') with the detector and weights the critic loss
    ``1/2 sum_j mean_b[w_b (Q_j(s_b, a_b) - y_b)^2]`` and the actor loss
    ``mean_b[w_b (alpha log pi(a~_b|s_b) - min_j Q_j(s_b, a~_b))]``; the entropy coefficient and the
    target networks are updated exactly as in SB3's SAC. With ``weight_fn="none"`` and no penalty it is
    :class:`~sb3_rlad.sac.OfflineSAC`, parameter for parameter.

    :param policy: The policy model to use (MlpPolicy, CnnPolicy, ...)
    :param env: The environment (or its id); default: the dataset's own env (spaces and evaluation only)
    :param dataset: An ``OfflineReplayBuffer`` or Minari dataset id(s)
    :param detector: A detector name (fitted on the dataset at the start of ``learn()``), a fitted
        detector or the path of its ``.pt`` file
    :param detector_kwargs: Hyperparameters of a detector given by name
    :param detector_fit_kwargs: ``fit()`` arguments of a detector given by name
    :param weight_fn: ``"inverse"``, ``"sigmoid"``, ``"exp"``, ``"none"`` or a callable; None: the
        detector's paper choice (1/x for Deep SVDD, sigmoid(-x) for DAGMM)
    :param w_max: Upper bound on the weights (None: unbounded)
    :param calibration: Score calibration: ``"auto"`` (the detector's), ``"ratio"``, ``"zscore"``, ``"none"``
    :param actor_weighting: Actor-loss weights: ``"next"`` (the critic's), ``"current"`` (w(s, a~)) or ``"none"``
    :param actor_penalty: lambda >= 0 of the actor penalty ``lambda mean_b z(s_b, a~_b)`` (0: none)
    :param actor_penalty_floor: Lower bound of z in the actor penalty (None: unbounded)
    :param target_penalty: beta >= 0 of the target penalty ``beta clip(z(s', a'), 0, c)`` (0: none)
    :param target_penalty_clip: Upper bound c of the standardized score in the target penalty
    :param max_abs_q: Bound on ``|Q|`` beyond which training stops with a ``DivergenceError``
    :param divergence_check_interval: Gradient steps between two divergence checks
    :param compile_update: Run the update as one ``torch.compile``'d graph (see :class:`~sb3_rlad.sac.OfflineSAC`)
    :param kwargs: SAC's arguments (learning_rate, batch_size, tau, gamma, ent_coef, target_update_interval,
        target_entropy, policy_kwargs, seed, device, verbose, tensorboard_log, ...)
    """

    def learn(
        self: SelfRLADSAC,
        total_timesteps: int,
        callback: Any = None,
        log_interval: int = 1000,
        tb_log_name: str = "RLADSAC",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfRLADSAC:
        return super().learn(total_timesteps, callback, log_interval, tb_log_name, reset_num_timesteps, progress_bar)
