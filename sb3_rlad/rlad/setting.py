"""
The recommended RLAD setting, and the paper's: what an RLAD class trains when it is given no RLAD argument.

The recommended setting is one rule for every dataset, which reads only the data: the detector is a behaviour
density of atanh(a) fitted on the better half of the episodes by return, its score is an actor penalty (no loss
weights), observations are standardized, and the strength of the penalty and the entropy coefficient follow the
share of the dataset's episodes that end in a termination (:func:`recommended_terms`).
"""

from dataclasses import dataclass
from typing import Any, Literal

from sb3_rlad.common.dataset_transforms import DatasetStatistics

Setting = Literal["recommended", "paper"]
SETTINGS = ("recommended", "paper")
# The detector of the recommended setting, with its arguments when none are given
RECOMMENDED_DETECTOR = "action_density"
RECOMMENDED_DETECTOR_KWARGS: dict[str, Any] = {"atanh_actions": True}
# A share of episodes ending in a termination from which the data gets the strong pull
TERMINAL_SHARE_THRESHOLD = 0.5


@dataclass(frozen=True)
class SettingTerms:
    """
    The RLAD terms of a setting that an RLAD class takes when its argument is left out.

    :param detector: Detector name
    :param weight_fn: Loss weights (``"none"``: no weights; None: the detector's paper choice)
    :param w_max: Upper bound on the weights
    :param detector_best_episodes: Share of the best episodes the detector is fitted on
    :param normalize_observations: Standardize observations with the dataset's mean and std
    """

    detector: str
    weight_fn: str | None
    w_max: float | None
    detector_best_episodes: float
    normalize_observations: bool


SETTING_TERMS = {
    "recommended": SettingTerms(RECOMMENDED_DETECTOR, "none", 1.0, 0.5, True),
    # The RLAD paper's form: Deep SVDD, its 1/x loss weights bounded by 1, no penalty (it collapses offline)
    "paper": SettingTerms("deep_svdd", None, 1.0, 1.0, False),
}


@dataclass(frozen=True)
class DataTerms:
    """
    The two terms of the recommended setting that the data decides.

    :param actor_penalty: lambda of the actor penalty
    :param ent_coef: The fixed entropy coefficient of the SAC-family hosts
    """

    actor_penalty: float
    ent_coef: float


def terminal_share(stats: DatasetStatistics) -> float:
    """
    :param stats: The dataset's statistics
    :return: The share of its episodes that end in a termination (not a time limit)
    """
    return stats.n_terminations / max(stats.n_episodes, 1)


def recommended_terms(stats: DatasetStatistics) -> DataTerms:
    """
    The actor penalty and entropy coefficient of the recommended setting for a dataset.

    Where most episodes end in a termination (a fall), a wrong action can end the episode, and the critic's
    values are least reliable on the states before it: the penalty pulls the policy to the behaviour density
    strongly (lambda 1), and the entropy coefficient is small (0.01), so that ``alpha log pi`` of the policy the
    pull holds narrow stays well below a reward per step in the bootstrapped values. Elsewhere the critic is left
    more room (lambda 0.1, entropy coefficient 0.05).

    :param stats: The dataset's statistics
    :return: The terms
    """
    if terminal_share(stats) >= TERMINAL_SHARE_THRESHOLD:
        return DataTerms(actor_penalty=1.0, ent_coef=0.01)
    return DataTerms(actor_penalty=0.1, ent_coef=0.05)


def setting_values(
    setting: Setting, stats: DatasetStatistics | None, given: dict[str, Any], entropy_from_data: bool
) -> tuple[dict[str, Any], dict[str, float]]:
    """
    Fill in the RLAD arguments an RLAD class was not given (None) from its setting.

    :param setting: ``"recommended"`` or ``"paper"``
    :param stats: The dataset's statistics (None: a model being loaded, whose zip holds the values)
    :param given: ``detector``, ``detector_kwargs``, ``weight_fn``, ``actor_penalty`` (a number, ``"auto"`` or None),
        ``normalize_observations`` and ``ent_coef`` as given
    :param entropy_from_data: Whether the host's entropy coefficient follows the data's rule
    :return: The values, and those of them that the data's rule chose
    """
    if setting not in SETTINGS:
        raise ValueError(f"setting must be one of {', '.join(SETTINGS)}, got {setting!r}")
    terms, recommended = SETTING_TERMS[setting], setting == "recommended"
    values = dict(given)
    for name in ("detector", "weight_fn", "normalize_observations"):
        if values[name] is None:
            values[name] = getattr(terms, name)
    if values["detector_kwargs"] is None and recommended and values["detector"] == RECOMMENDED_DETECTOR:
        values["detector_kwargs"] = dict(RECOMMENDED_DETECTOR_KWARGS)
    if values["actor_penalty"] is None:
        values["actor_penalty"] = "auto" if recommended else 0.0
    data = None if stats is None else recommended_terms(stats)
    chosen: dict[str, float] = {}
    if values["actor_penalty"] == "auto":
        # Without a dataset (SB3's load() builds the model so) the zip's value replaces it
        values["actor_penalty"] = 0.0 if data is None else data.actor_penalty
        if data is not None:
            chosen["actor_penalty"] = data.actor_penalty
    if values["ent_coef"] is None and recommended and entropy_from_data and data is not None:
        values["ent_coef"] = chosen["ent_coef"] = data.ent_coef
    return values, chosen
