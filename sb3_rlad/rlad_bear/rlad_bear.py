from typing import Any, TypeVar

from sb3_rlad.bear import BEAR
from sb3_rlad.rlad import RLADMixin

SelfRLADBEAR = TypeVar("SelfRLADBEAR", bound="RLADBEAR")


class RLADBEAR(RLADMixin, BEAR):
    """
    :class:`~sb3_rlad.BEAR` with the RLAD terms of an anomaly detector's score (see
    :class:`~sb3_rlad.rlad.RLADMixin`). The detector scores ``(s', a'*)``, the action whose value the target uses:
    the weights ``w(s', a'*)`` multiply the per-sample Bellman error, and the policy-improvement term of the actor
    loss (``actor_weighting``), never the MMD term (the support constraint, which an atypical bootstrap should not
    loosen); the target penalty is subtracted from ``v(s', a'*)`` inside the discount, the actor penalty is added to
    the policy-improvement term. With ``weight_fn="none"`` and no penalty it is :class:`~sb3_rlad.BEAR`.

    :param policy: The policy model to use (``MlpPolicy``: :class:`~sb3_rlad.bear.BEARPolicy`)
    :param env: The environment (or its id); default: the dataset's own env (spaces and evaluation only)
    :param kwargs: :class:`~sb3_rlad.BEAR`'s arguments and the RLAD ones (detector, detector_kwargs,
        detector_fit_kwargs, weight_fn, w_max, calibration, actor_weighting, actor_penalty, actor_penalty_floor,
        target_penalty, target_penalty_clip)
    """

    # BEAR keeps its references' coefficient (0)
    entropy_from_data = False

    def learn(
        self: SelfRLADBEAR,
        total_timesteps: int,
        callback: Any = None,
        log_interval: int = 1000,
        tb_log_name: str = "RLADBEAR",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfRLADBEAR:
        return super().learn(total_timesteps, callback, log_interval, tb_log_name, reset_num_timesteps, progress_bar)
