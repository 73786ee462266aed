from typing import Any, TypeVar

from sb3_rlad.rlad import RLADMixin
from sb3_rlad.tqc import OfflineTQC

SelfRLADTQC = TypeVar("SelfRLADTQC", bound="RLADTQC")


class RLADTQC(RLADMixin, OfflineTQC):
    """
    Truncated Quantile Critics (TQC) trained offline with anomaly-detection weights (RLAD).

    Paper: "Mitigating overestimation in offline reinforcement learning with anomaly detection" (RLAD);
    TQC: https://arxiv.org/abs/2005.04269. Every gradient step draws a' ~ pi(s') for the truncated
    quantile target, scores (s', a') with the detector and weights each sample's quantile Huber loss:
    ``mean_b[w_b mean_{n,k,j} rho(z_j(s', a') - theta_{n,k}(s_b, a_b))]``; the actor loss
    ``mean_b[w_b (alpha log pi(a~_b|s_b) - mean_{n,k} theta_{n,k}(s_b, a~_b))]`` is weighted too. The
    entropy coefficient and the target network are updated exactly as in sb3-contrib's TQC. With
    ``weight_fn="none"`` and no penalty it is :class:`~sb3_rlad.tqc.OfflineTQC`, parameter for parameter.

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
    :param max_abs_q: Bound on ``|quantile|`` beyond which training stops with a ``DivergenceError``
    :param divergence_check_interval: Gradient steps between two divergence checks
    :param kwargs: TQC's arguments (learning_rate, batch_size, tau, gamma, ent_coef, target_update_interval,
        target_entropy, top_quantiles_to_drop_per_net, policy_kwargs, seed, device, verbose, tensorboard_log, ...)
    """

    def learn(
        self: SelfRLADTQC,
        total_timesteps: int,
        callback: Any = None,
        log_interval: int = 1000,
        tb_log_name: str = "RLADTQC",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfRLADTQC:
        return super().learn(total_timesteps, callback, log_interval, tb_log_name, reset_num_timesteps, progress_bar)
