from typing import Any, TypeVar

from sb3_rlad.cql import CQL
from sb3_rlad.rlad import RLADMixin

SelfRLADCQL = TypeVar("SelfRLADCQL", bound="RLADCQL")


class RLADCQL(RLADMixin, CQL):
    """
    :class:`CQL` with the RLAD terms of an anomaly detector's score (see :class:`~sb3_rlad.rlad.RLADMixin`): the
    weights w(s', a'~pi(s')) multiply the per-sample Bellman error and the actor loss as in
    :class:`~sb3_rlad.RLADSAC`, and the penalties act on the target and the actor loss as there; the
    conservative regularizer stays unweighted (it acts on sampled actions, not on the bootstrap), and so does the
    behaviour-cloning warm start. With ``weight_fn="none"`` and no penalty it is :class:`CQL`.

    :param policy: The policy model to use (MlpPolicy, ...)
    :param env: The environment (or its id); default: the dataset's own env (spaces and evaluation only)
    :param kwargs: :class:`CQL`'s arguments and the RLAD ones (detector, detector_kwargs, detector_fit_kwargs,
        weight_fn, w_max, calibration, actor_weighting, actor_penalty, actor_penalty_floor, target_penalty,
        target_penalty_clip)
    """

    def learn(
        self: SelfRLADCQL,
        total_timesteps: int,
        callback: Any = None,
        log_interval: int = 1000,
        tb_log_name: str = "RLADCQL",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfRLADCQL:
        return super().learn(total_timesteps, callback, log_interval, tb_log_name, reset_num_timesteps, progress_bar)
