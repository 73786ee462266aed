from typing import Any, TypeVar

from sb3_rlad.rlad import RLADMixin
from sb3_rlad.td3 import OfflineTD3

SelfRLADTD3 = TypeVar("SelfRLADTD3", bound="RLADTD3")


class RLADTD3(RLADMixin, OfflineTD3):
    """
    Twin Delayed DDPG (TD3) trained offline with anomaly-detection weights (RLAD).

    Paper: "Mitigating overestimation in offline reinforcement learning with anomaly detection" (RLAD);
    TD3: https://arxiv.org/abs/1802.09477. Every gradient step takes the smoothed target action
    a' = clip(pi_target(s') + clip(noise), -1, 1) of TD3's target, scores (s', a') with the detector and
    weights the critic loss ``sum_j mean_b[w_b (Q_j(s_b, a_b) - y_b)^2]``; every ``policy_delay`` steps
    the actor loss ``-mean_b[w_b Q_1(s_b, pi(s_b))]`` is weighted too (``actor_weighting="current"``
    scores (s, pi(s)) instead), and the target networks are updated exactly as in SB3's TD3. With
    ``weight_fn="none"`` and no penalty it is :class:`~sb3_rlad.td3.OfflineTD3`, parameter for parameter.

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
    :param actor_weighting: Actor-loss weights: ``"next"`` (the critic's), ``"current"`` (w(s, pi(s))) or ``"none"``
    :param max_abs_q: Bound on ``|Q|`` beyond which training stops with a ``DivergenceError``
    :param divergence_check_interval: Gradient steps between two divergence checks
    :param actor_penalty: lambda >= 0 of the actor penalty (SPOT's form on this host; 0: none)
    :param actor_penalty_floor: Lower bound of z in the actor penalty (None: unbounded)
    :param target_penalty: beta >= 0 of the target penalty ``beta clip(z(s', a'), 0, c)`` (0: none)
    :param target_penalty_clip: Upper bound c of the standardized score in the target penalty
    :param compile_update: Run the update as ``torch.compile``'d graphs (see :class:`~sb3_rlad.td3.OfflineTD3`)
    :param kwargs: TD3's arguments (learning_rate, batch_size, tau, gamma, policy_delay, target_policy_noise,
        target_noise_clip, policy_kwargs, seed, device, verbose, tensorboard_log, ...)
    """

    # TD3 has no entropy coefficient
    entropy_from_data = False

    def learn(
        self: SelfRLADTD3,
        total_timesteps: int,
        callback: Any = None,
        log_interval: int = 1000,
        tb_log_name: str = "RLADTD3",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfRLADTD3:
        return super().learn(total_timesteps, callback, log_interval, tb_log_name, reset_num_timesteps, progress_bar)
