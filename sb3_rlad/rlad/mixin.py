"""RLAD: an anomaly detector's score keeps an offline learner near its data, as loss weights and penalties."""

import inspect
import os
import warnings
from pathlib import Path
from typing import Any, ClassVar, Literal, TypeVar

import torch as th

from sb3_rlad.common.files import file_sha256
from sb3_rlad.common.mixed_buffer import MixedReplayBuffer
from sb3_rlad.common.offline import OfflineAlgorithm, as_offline_buffer
from sb3_rlad.common.offline_buffer import OfflineReplayBuffer
from sb3_rlad.common.validation import is_finite_number, is_share, is_whole_number
from sb3_rlad.detectors import BaseDetector, DetectorFileError, load_detector, make_detector
from sb3_rlad.detectors.inputs import DetectorData
from sb3_rlad.detectors.registry import DETECTOR_REGISTRY, registered_detector
from sb3_rlad.rlad.setting import SETTING_TERMS, Setting, setting_values, terminal_share
from sb3_rlad.rlad.terms import RLADTerms
from sb3_rlad.rlad.weights import WeightFunction, score_weighting

ActorWeighting = Literal["next", "current", "none"]
SelfRLADMixin = TypeVar("SelfRLADMixin", bound="RLADMixin")


def detector_path(model_path: str | os.PathLike) -> Path:
    """
    :param model_path: Path of an SB3 zip (``.zip`` optional, as in ``save()``)
    :return: The detector file saved next to it: ``model.zip`` -> ``model.detector.pt``
    """
    path = Path(model_path)
    return path.with_name(path.name.removesuffix(".zip") + ".detector.pt")


class RLADMixin(OfflineAlgorithm):
    """
    Mixin of the RLAD algorithms: an offline algorithm that keeps its learner near the data with the score
    ``u(s, a)`` of an anomaly detector, in three ways that combine:

    - **loss weights** (the RLAD paper): the per-sample critic and actor losses are multiplied by
      ``w = f(u(s', a'))``, a' the action the target bootstraps from (``weight_fn``, ``w_max``, ``calibration``,
      ``actor_weighting``);
    - an **actor penalty** ``lambda mean_b z(s_b, a~_b)``, a~ ~ pi(s_b), differentiated through the detector
      into the action; the host's own actor objective is then divided by its batch mean ``|Q|`` (as SPOT does), so
      that lambda does not depend on the reward scale (``actor_penalty``);
    - a **target penalty**: the bootstrap value at (s', a') loses ``beta min(max(z(s', a'), 0), c)``, i.e.
      ``y = r + gamma (1 - d) (Q'(s', a') [- alpha log pi(a'|s')] - beta clip(z(s', a'), 0, c))``
      (anti-exploration, as SAC-RND; ``target_penalty``, ``target_penalty_clip``).

    ``z = (u - median) / spread`` is the score standardized by the detector's training scores: 0 at the
    training median, about 1 per robust standard deviation above it. The target penalty is clipped below at 0 so
    that typical pairs are not rewarded (it only pushes values down where the data has no support), and above at
    ``c`` so that one wildly anomalous a' cannot dominate a target; the actor penalty is not clipped above, so its
    gradient keeps pulling far-off actions back, and below only at ``actor_penalty_floor`` (unbounded, it also
    draws the policy towards the density's mode). With ``actor_penalty = target_penalty = 0`` the update is the
    paper's, bit for bit.

    An argument left out takes the value of ``setting``: ``"recommended"`` (the default, the zoo's ``default:``
    entry) is a behaviour density of atanh(a) fitted on the better half of the episodes, its score as an actor
    penalty without loss weights, standardized observations, and an actor penalty and fixed entropy coefficient
    that follow the share of the dataset's episodes ending in a termination
    (:func:`~sb3_rlad.rlad.setting.recommended_terms`); ``"paper"`` is the RLAD paper's form: Deep SVDD and its
    loss weights bounded by 1, no penalty, raw observations, the host's own entropy coefficient.

    Put it first in the bases of an offline algorithm (``class RLADSAC(RLADMixin, OfflineSAC)``): the model passes
    its :class:`~sb3_rlad.rlad.terms.RLADTerms` into the host's update (``update_terms``). A detector
    given by name is fitted on the dataset before the first update. ``save()`` writes the detector next to the
    zip (``model.detector.pt``), never into it.

    :param setting: ``"recommended"`` or ``"paper"``: the values of the arguments left out (see above)
    :param detector: A registered detector name (fitted on the dataset at the start of ``learn()``),
        a fitted detector, or the path of a ``.pt`` detector file; None: the setting's (``action_density``,
        ``deep_svdd``)
    :param detector_kwargs: Hyperparameters of a detector given by name; None: ``atanh_actions=True`` for the
        recommended setting's ``action_density``, else the detector's defaults
    :param detector_fit_kwargs: ``fit()`` arguments of a detector given by name (epochs, batch_size, ...);
        the seed defaults to the model's
    :param detector_best_episodes: Share of the dataset's episodes, those with the highest returns, whose pairs a
        detector given by name is fitted on (1: every pair): the penalties then pull the policy towards the better
        behaviour of a mixture, while the critic learns from every transition. The refits of fine-tuning use
        every pair; None: the setting's (0.5, 1) for a detector given by name, else 1
    :param weight_fn: ``"inverse"``, ``"sigmoid"``, ``"exp"``, ``"none"`` (no loss weights; the detector is still
        used by a penalty) or a callable; None: the setting's (``"none"``; for the paper's setting the paper's choice
        for the detector: 1/x for Deep SVDD, sigmoid(-x) for DAGMM)
    :param w_max: Upper bound on the weights (None: unbounded, with ``calibration="none"`` the paper's raw f)
    :param calibration: ``"auto"`` (the detector's own), ``"ratio"``, ``"zscore"`` or ``"none"``
    :param actor_weighting: Weights of the actor loss: ``"next"`` (the critic's weights w(s', a')),
        ``"current"`` (w(s, a~) with a~ ~ pi(s)) or ``"none"``
    :param actor_penalty: lambda >= 0 of the actor penalty (0: none), or ``"auto"``: the data's rule
        (:func:`~sb3_rlad.rlad.setting.recommended_terms`); needs a detector whose score is differentiable
        (``detector.differentiable``); None: the setting's (``"auto"``, 0)
    :param actor_penalty_floor: A lower bound of z in the actor penalty: actions more typical than it gain
        nothing more (0: no reward below the training median); None: unbounded
    :param target_penalty: beta >= 0 of the target penalty (0: none)
    :param target_penalty_clip: Upper bound c > 0 of the standardized score in the target penalty
    :param normalize_observations: Standardize the dataset's observations with its mean and std (a copy of a given
        buffer; ``predict()`` standardizes the environment's observations alike); None: the setting's (True, False)
    :param ent_coef: The host's entropy coefficient (SAC, TQC, CrossQ, CQL, BEAR); None: the data's rule in the
        recommended setting (:func:`~sb3_rlad.rlad.setting.recommended_terms`; BEAR keeps its own), else the host's
        default
    :param kwargs: The host algorithm's arguments
    """

    # Whether the recommended setting chooses the host's entropy coefficient from the data
    entropy_from_data: ClassVar[bool] = True
    # The terms the host's update takes (set up with the model)
    update_terms: RLADTerms

    def __init__(
        self,
        policy: Any,
        env: Any = None,
        *,
        setting: Setting = "recommended",
        detector: str | BaseDetector | os.PathLike | None = None,
        detector_kwargs: dict[str, Any] | None = None,
        detector_fit_kwargs: dict[str, Any] | None = None,
        detector_best_episodes: float | None = None,
        weight_fn: str | WeightFunction | None = None,
        w_max: float | None = 1.0,
        calibration: str = "auto",
        actor_weighting: ActorWeighting = "next",
        actor_penalty: float | Literal["auto"] | None = None,
        actor_penalty_floor: float | None = None,
        target_penalty: float = 0.0,
        target_penalty_clip: float = 10.0,
        normalize_observations: bool | None = None,
        ent_coef: float | str | None = None,
        **kwargs: Any,
    ):
        if actor_weighting not in ("next", "current", "none"):
            raise ValueError(f"actor_weighting must be 'next', 'current' or 'none', got {actor_weighting!r}")
        dataset = kwargs.get("dataset")
        buffer = None if dataset is None else as_offline_buffer(dataset, kwargs.get("device", "auto"))
        given = {"detector": detector, "detector_kwargs": detector_kwargs, "weight_fn": weight_fn,
                 "actor_penalty": actor_penalty, "normalize_observations": normalize_observations,
                 "ent_coef": ent_coef}  # fmt: skip
        stats = None if buffer is None else buffer.stats
        values, chosen = setting_values(setting, stats, given, self.entropy_from_data)
        self.setting = setting
        self.normalize_observations = values["normalize_observations"]
        if buffer is not None:
            kwargs["dataset"] = self._setting_dataset(buffer, kwargs.get("device", "auto"))
        if values["ent_coef"] is not None:
            if not _host_takes(type(self), "ent_coef"):
                raise ValueError(f"{type(self).__name__} has no entropy coefficient: ent_coef must be left out")
            kwargs["ent_coef"] = values["ent_coef"]
        detector, detector_kwargs, weight_fn = values["detector"], values["detector_kwargs"], values["weight_fn"]
        _check_penalties(values["actor_penalty"], actor_penalty_floor, target_penalty, target_penalty_clip)
        self.actor_penalty = float(values["actor_penalty"])
        self.actor_penalty_floor = None if actor_penalty_floor is None else float(actor_penalty_floor)
        self.target_penalty = float(target_penalty)
        self.target_penalty_clip = float(target_penalty_clip)
        # Set by finetune(): the penalties' decay and reach, and the detector's refits on the online transitions
        self.penalty_decay_steps = 0
        self.penalty_final_scale = 0.0
        self.online_penalty_scale = 1.0
        # The coming batches' layout (batch size, dataset rows, online share; None: every row penalized alike) and
        # each row's share of the penalties
        self._row_penalty_key: tuple[int, int, float] | None = None
        self._row_penalty_scales: th.Tensor | None = None
        self.detector_refit_interval = 0
        self.detector_refits = 0
        self.weight_fn = weight_fn
        self.w_max = w_max
        self.calibration = calibration
        self.actor_weighting = actor_weighting
        self.detector_name = detector if isinstance(detector, str) and not _is_file(detector) else None
        self.detector_kwargs = detector_kwargs or {}
        self.detector_fit_kwargs = detector_fit_kwargs or {}
        if detector_best_episodes is None:
            detector_best_episodes = 1.0 if self.detector_name is None else SETTING_TERMS[setting].detector_best_episodes
        _check_best_episodes(detector_best_episodes, fitted_detector=self.detector_name is None)
        self.detector_best_episodes = float(detector_best_episodes)
        self.detector: BaseDetector | None = None
        # SHA-256 of the detector file written by the last save(): load() checks the file beside the zip against it
        self.detector_file_sha256: str | None = None
        self._pending_detector = None if self.detector_name else detector
        if self.detector_name is not None:  # bad settings are refused now, not when learn() fits the detector
            self._check_differentiable(registered_detector(self.detector_name, self.detector_kwargs))
            make_detector(self.detector_name, **self.detector_kwargs)
            try:
                BaseDetector.check_fit_arguments(**self.detector_fit_kwargs)
            except ValueError as error:
                raise ValueError(f"detector_fit_kwargs: {error}") from error
        super().__init__(policy, env, **kwargs)
        if chosen and self.verbose >= 1:
            rule = ", ".join(f"{name}={value:g}" for name, value in chosen.items())
            share = terminal_share(self.dataset.stats)
            print(f"{self.dataset.dataset_name}: {share:.0%} of its episodes end in a termination, so {rule}")

    def set_dataset(self, dataset: Any) -> None:
        """
        Use ``dataset`` as the model's replay buffer, for instance after :meth:`load`; its observations standardized
        as the model's were, if they were.

        :param dataset: An ``OfflineReplayBuffer`` on the model's device, an SB3 replay buffer, or Minari id(s)
        """
        super().set_dataset(self._setting_dataset(dataset, self.device))

    def _setting_dataset(self, dataset: Any, device: Any) -> OfflineReplayBuffer:
        """The dataset as a buffer, its observations standardized if ``normalize_observations`` says so."""
        buffer = as_offline_buffer(dataset, device)
        return buffer.standardized() if getattr(self, "normalize_observations", False) else buffer

    @property
    def weights_losses(self) -> bool:
        """:return: Whether the losses are weighted (``weight_fn`` is not ``"none"``)"""
        return self.weight_fn != "none"

    @property
    def uses_detector(self) -> bool:
        """:return: Whether the update uses the detector: loss weights or a penalty"""
        return self.weights_losses or self.actor_penalty > 0 or self.target_penalty > 0

    def _check_differentiable(self, detector_class: type[BaseDetector]) -> None:
        """Refuse an actor penalty with a detector whose score has no gradient."""
        if self.actor_penalty > 0 and not detector_class.differentiable:
            raise ValueError(
                f"actor_penalty={self.actor_penalty:g} differentiates the detector's score, but {detector_class.__name__} "
                "has no differentiable score: use a detector with differentiable = True (deep_svdd, dagmm, "
                "action_density, vae, rnd) or set actor_penalty=0 (the target penalty and the weights need no gradient)"
            )

    def _setup_model(self) -> None:
        super()._setup_model()
        self.update_terms = RLADTerms(self)
        # Multiplies both penalties: 1 offline, decayed by finetune(penalty_decay_steps=...)
        self.penalty_scale = th.ones((), device=self.device)
        if self._pending_detector is not None:
            self.set_detector(self._pending_detector)
            self._pending_detector = None

    # Detector

    def set_detector(self, detector: BaseDetector | str | os.PathLike) -> None:
        """
        Use a fitted detector (or the ``.pt`` file of one) for the weights. It must take the model's observation
        and action dimensions; one fitted on a dataset of another name than the model's gives a warning.

        :param detector: The detector or its file
        """
        if not isinstance(detector, BaseDetector):
            detector = load_detector(detector, device=self.device)
        self._check_differentiable(type(detector))
        detector = detector.to(self.device).requires_grad_(False)
        obs_dim = int(self.observation_space.shape[0])  # type: ignore[index]
        action_dim = int(self.action_space.shape[0])  # type: ignore[index]
        detector.check_spaces(obs_dim, action_dim, "the model's spaces")
        self._warn_if_fitted_on_another_dataset(detector)
        self.detector = detector
        self._weighting = score_weighting(
            detector,
            weight_fn=self.weight_fn,
            calibration=self.calibration,
            w_max=self.w_max,
        )
        # fit() and load_detector() guarantee a finite median and a positive spread
        self._score_median = detector.calibration_stats["median"]
        self._score_scale = 1.0 / detector.calibration_stats["spread"]

    def _warn_if_fitted_on_another_dataset(self, detector: BaseDetector) -> None:
        """A detector may serve several datasets of one env, so another dataset name only gives a warning."""
        model_dataset = getattr(self, "dataset_name", None)
        if detector.dataset_name is not None and model_dataset is not None and detector.dataset_name != model_dataset:
            warnings.warn(
                f"The detector was fitted on the dataset {detector.dataset_name}, the model's is {model_dataset}: "
                "its scores are anomaly scores relative to the former",
                UserWarning,
            )

    def fit_detector(self, progress_bar: bool = False) -> BaseDetector:
        """
        Fit the detector named at construction on the dataset's (observation, action) pairs, those of its best
        episodes if ``detector_best_episodes < 1``.

        :param progress_bar: Show the fit's progress (epochs, loss), as ``learn(progress_bar=True)`` does
        :return: The fitted detector
        """
        if self.detector_name is None:
            raise ValueError("No detector name to fit: this model was given a fitted detector")
        detector = make_detector(self.detector_name, **self.detector_kwargs)
        fit_kwargs = {"seed": self.seed, "progress_bar": progress_bar, **self.detector_fit_kwargs}
        data: DetectorData = self.dataset
        n_pairs = self.dataset.size()
        if self.detector_best_episodes < 1:
            rows = self.dataset.best_episodes(self.detector_best_episodes)
            data, n_pairs = (self.dataset.observations[rows], self.dataset.actions[rows]), len(rows)
        if self.verbose >= 1:
            print(f"Fitting the {self.detector_name} detector on {self.dataset.dataset_name} ({n_pairs:,} pairs)")
        detector.fit(data, device=self.device, **fit_kwargs)
        detector.dataset_name = self.dataset.dataset_name
        if self.verbose >= 1:
            print(f"Fitted in {detector.fit_metadata['fit_seconds']:.1f} s")
        self.set_detector(detector)
        return detector

    def _ensure_detector(self, progress_bar: bool = False) -> None:
        if self.uses_detector and self.detector is None:
            self.fit_detector(progress_bar)

    def _setup_learn(
        self,
        total_timesteps: int,
        callback: Any = None,
        reset_num_timesteps: bool = True,
        tb_log_name: str = "run",
        progress_bar: bool = False,
    ) -> Any:
        self._ensure_detector(progress_bar)
        return super()._setup_learn(total_timesteps, callback, reset_num_timesteps, tb_log_name, progress_bar)

    def train(self, gradient_steps: int, batch_size: int = 64) -> None:
        self._ensure_detector()
        rows = None
        if self.online_penalty_scale < 1 and isinstance(self.replay_buffer, MixedReplayBuffer):
            rows = (batch_size, self.replay_buffer.offline_rows(batch_size), self.online_penalty_scale)
        # A new tensor only when the rows change, so that a compiled update keeps its graph
        if rows != self._row_penalty_key:
            self._row_penalty_key = rows
            self._row_penalty_scales = None if rows is None else _row_penalty_scales(*rows, device=self.device)
        super().train(gradient_steps, batch_size)

    @property
    def _penalized_rows(self) -> int | None:
        """:return: How many of the batch's first rows the actor penalty scores: None for all, the dataset's rows when
        the online ones are spared"""
        layout = self._row_penalty_key
        return layout[1] if layout is not None and layout[2] == 0 else None

    # Weights and penalties used by train()

    def standardized_scores(self, scores: th.Tensor) -> th.Tensor:
        """
        :param scores: The detector's scores u, shape (batch,)
        :return: ``z = (u - median) / spread`` with the detector's training-score statistics, same shape
        """
        return (scores - self._score_median) * self._score_scale

    def bootstrap_weights(self, next_observations: th.Tensor, next_actions: th.Tensor) -> th.Tensor | None:
        """
        :param next_observations: s' of the batch
        :param next_actions: a' ~ pi(s'), the actions the target bootstraps from
        :return: Detached weights w(s', a') of shape (batch, 1), or None without weighting
        """
        return self.update_terms.bootstrap(next_observations, next_actions)[0]

    # Fine-tuning

    def finetune(
        self: SelfRLADMixin,
        total_timesteps: int,
        env: Any = None,
        callback: Any = None,
        *,
        penalty_decay_steps: int | None = None,
        penalty_final_scale: float | None = None,
        online_penalty_scale: float | None = None,
        detector_refit_interval: int | None = None,
        **kwargs: Any,
    ) -> SelfRLADMixin:
        """
        :meth:`OfflineAlgorithm.finetune`, with the RLAD terms online. By default the detector stays the one fitted
        on the dataset and the weights and penalties keep their strength and reach. Three settings change that, saved
        with the model (a resumed fine-tuning continues them; the two schedules count environment steps of
        fine-tuning): ``penalty_decay_steps`` scales both penalties linearly down to ``penalty_final_scale`` of their strength
        (SPOT's schedule for its actor penalty, which its authors end at 0.2),
        ``online_penalty_scale`` sets both penalties' share on the batch's online rows (0: the states the agent visits
        itself train on the host's plain losses while the dataset's rows keep the full penalties), and
        ``detector_refit_interval`` refits the detector on the dataset and the online transitions so far
        (:meth:`refit_detector`), so that the actions the agent has tried count as supported (a refit that falls on
        the call's last step, which no update would use, is done at the first step of the next call).

        :param total_timesteps: Environment steps to take
        :param env: Environment to collect in; default: the model's
        :param callback: Callback(s) called at every environment step
        :param penalty_decay_steps: Environment steps over which the penalties decay to ``penalty_final_scale``
            (0: they stay); default: the value of the previous call (0 at first)
        :param penalty_final_scale: Share of the penalties' strength at the end of the decay and after it, in
            [0, 1]; default: the value of the previous call (0 at first)
        :param online_penalty_scale: Share of the penalties' strength on the online rows of each batch, in [0, 1]
            (1: the same as on the dataset's rows, 0: none); default: the value of the previous call (1 at first).
            The actor penalty is a mean weighted by the shares, so a batch of online rows only
            (``offline_fraction=0``) keeps its full strength for any share above 0
        :param detector_refit_interval: Environment steps between two refits of the detector (0: never); default:
            the value of the previous call (0 at first)
        :param kwargs: :meth:`OfflineAlgorithm.finetune`'s other arguments
        :return: The fine-tuned model
        """
        schedules: dict[str, Any] = {
            "penalty_decay_steps": penalty_decay_steps,
            "detector_refit_interval": detector_refit_interval,
        }
        shares: dict[str, Any] = {"penalty_final_scale": penalty_final_scale, "online_penalty_scale": online_penalty_scale}
        self.check_finetune_arguments(total_timesteps, self._collecting_envs(env), **schedules, **shares, **kwargs)
        for name, steps in schedules.items():
            if steps is not None:
                setattr(self, name, steps)
        for name, share in shares.items():
            if share is not None:
                setattr(self, name, float(share))
        self._update_penalty_scale()
        return super().finetune(total_timesteps, env, callback, **kwargs)

    @classmethod
    def check_finetune_arguments(
        cls,
        total_timesteps: int,
        n_envs: int = 1,
        *,
        penalty_decay_steps: int | None = None,
        penalty_final_scale: float | None = None,
        online_penalty_scale: float | None = None,
        detector_refit_interval: int | None = None,
        **kwargs: Any,
    ) -> None:
        """:meth:`OfflineAlgorithm.check_finetune_arguments`, and the RLAD terms' settings of :meth:`finetune`"""
        schedules = {"penalty_decay_steps": penalty_decay_steps, "detector_refit_interval": detector_refit_interval}
        for name, steps in schedules.items():
            if steps is not None and not is_whole_number(steps, 0):
                raise ValueError(f"{name} must be a whole number >= 0, got {steps!r}")
        shares = {"penalty_final_scale": penalty_final_scale, "online_penalty_scale": online_penalty_scale}
        for name, share in shares.items():
            if share is not None and not is_share(share):
                raise ValueError(f"{name} must be a number in [0, 1], got {share!r}")
        super().check_finetune_arguments(total_timesteps, n_envs, **kwargs)

    def _on_step(self) -> None:
        super()._on_step()
        if self.penalty_decay_steps:
            self._update_penalty_scale()
        # A refit due at the last step of this call would train on nothing: the next call's first step does it
        due = self.online_timesteps >= (self.detector_refits + 1) * self.detector_refit_interval
        if self.detector_refit_interval and due and self.num_timesteps < self._total_timesteps:
            self.refit_detector()

    def _update_penalty_scale(self) -> None:
        """The penalties' share of their strength at the current environment step of fine-tuning."""
        progress = self.online_timesteps / self.penalty_decay_steps if self.penalty_decay_steps else 0.0
        self.penalty_scale.fill_(max(self.penalty_final_scale, 1.0 - progress))

    def refit_detector(self) -> BaseDetector:
        """
        Fit a new detector of the current one's class and hyperparameters (and the model's ``detector_fit_kwargs``)
        on the dataset and the online transitions of fine-tuning, and use it: its calibration is then that of the
        grown data.

        :return: The new detector
        """
        if not isinstance(self.replay_buffer, MixedReplayBuffer):
            raise ValueError(f"This {type(self).__name__} holds no online transitions: refit the detector while fine-tuning")
        if self.detector is None:
            raise ValueError(f"This {type(self).__name__} has no detector to refit")
        detector = type(self.detector)(**self.detector.get_params())
        fit_kwargs = {"seed": self.seed, **self.detector_fit_kwargs}
        detector.fit(self.replay_buffer.observation_action_pairs(), device=self.device, **fit_kwargs)
        detector.dataset_name = self.detector.dataset_name
        self.detector_refits += 1
        if self.verbose >= 1:
            online, offline = self.replay_buffer.online_size, self.dataset.size()
            print(f"Refitted the detector on {online:,} online and {offline:,} offline pairs")
        self.set_detector(detector)
        return detector

    def sample_weights(self, observations: th.Tensor, actions: th.Tensor) -> th.Tensor:
        """
        :param observations: Observations as the model sees them (after the dataset's transforms)
        :param actions: Actions in the model's [-1, 1] scale
        :return: The weights f(score(s, a)) of the model's detector and weighting, shape (n,), no gradient
        """
        if self.detector is None:
            raise ValueError(f"This {type(self).__name__} has no detector: fit one (learn() or fit_detector()) or load one")
        return self._weighting(self.detector.score(observations, actions))

    # Saving

    def _excluded_save_params(self) -> list[str]:
        excluded = [
            *super()._excluded_save_params(),
            "detector",
            "_pending_detector",
            "_weighting",
            "_score_median",
            "_score_scale",
            "penalty_scale",
            "_row_penalty_scales",
            "_row_penalty_key",
        ]
        return excluded + (["weight_fn"] if callable(self.weight_fn) else [])

    def save(self, path: Any, exclude: Any = None, include: Any = None) -> None:
        """
        Save the detector next to the zip (``model.zip`` -> ``model.detector.pt``), then the SB3 zip, which records
        the detector file's SHA-256: each write is atomic, and a save interrupted between the two leaves a pair that
        :meth:`load` refuses instead of pairing a model with another detector.

        :param path: Path of the zip (a file path: the detector needs a place beside it)
        :param exclude: Names of parameters to leave out, as in SB3
        :param include: Names of parameters to add, as in SB3
        """
        if not isinstance(path, str | os.PathLike):
            raise TypeError(f"{type(self).__name__}.save() needs a file path, got {type(path).__name__}")
        self.check_divergence()  # before the detector file: a diverged model writes nothing
        self.detector_file_sha256 = None
        if self.detector is not None:
            self.detector.save(detector_path(path))
            self.detector_file_sha256 = file_sha256(detector_path(path))
        super().save(Path(path), exclude, include)

    @classmethod
    def load(  # type: ignore[override]
        cls: type[SelfRLADMixin],
        path: Any,
        env: Any = None,
        device: Any = "auto",
        *,
        dataset: Any = None,
        detector: BaseDetector | str | os.PathLike | None = None,
        **kwargs: Any,
    ) -> SelfRLADMixin:
        """
        Load a model and its detector (``detector=`` or the ``.detector.pt`` file next to the zip).

        :param path: The zip file
        :param env: Environment to evaluate with; default: the dataset's env, if a dataset is given
        :param device: Device of the model
        :param dataset: Dataset to continue training on (optional for prediction and evaluation)
        :param detector: A fitted detector or its file, instead of the one saved next to the zip
        :param kwargs: Passed to SB3's ``load()`` (``weight_fn=`` restores a callable weight function)
        :return: The model
        """
        model = super().load(path, env, device, dataset=dataset, **kwargs)
        if not model.uses_detector:
            return model
        if detector is None:
            detector = detector_path(path)
            _check_detector_file(detector, path, model.detector_file_sha256)
        model.set_detector(detector)
        return model


def _check_detector_file(detector: Path, model_path: Any, sha256: str | None) -> None:
    """
    Refuse a missing detector file beside a zip, and one that is not the file the zip was saved with.

    :param detector: The detector file beside the zip
    :param model_path: The zip
    :param sha256: The detector file's SHA-256 recorded in the zip (None in zips of earlier versions: not checked)
    """
    if not detector.exists():
        raise FileNotFoundError(
            f"The detector file {detector} of {model_path} is missing: pass detector= (a fitted detector or .pt file)"
        )
    if sha256 is not None and file_sha256(detector) != sha256:
        raise DetectorFileError(
            f"The detector file {detector} is not the one {model_path} was saved with (a save interrupted between the "
            "two files, or a file copied from another model): pass detector= to use it anyway"
        )


def _row_penalty_scales(batch_size: int, offline_rows: int, online_scale: float, device: th.device) -> th.Tensor:
    """:return: The penalties' share on each row of a batch, shape (batch_size,): 1 on its first ``offline_rows`` (the
    dataset's), ``online_scale`` on the others"""
    scales = th.full((batch_size,), online_scale, device=device)
    scales[:offline_rows] = 1.0
    return scales


def _is_file(value: str) -> bool:
    """:return: Whether a detector given as text is a file: a registered name never is (a file of that name aside)"""
    return value not in DETECTOR_REGISTRY and (value.endswith(".pt") or os.path.isfile(value))


def _host_takes(cls: type, argument: str) -> bool:
    """:return: Whether a class after :class:`RLADMixin` in ``cls``'s bases takes ``argument`` in its constructor"""
    hosts = cls.__mro__[cls.__mro__.index(RLADMixin) + 1 :]
    return any(argument in inspect.signature(vars(host)["__init__"]).parameters for host in hosts if "__init__" in vars(host))


def _check_best_episodes(detector_best_episodes: float, fitted_detector: bool) -> None:
    """Refuse a share of the episodes outside (0, 1], or one below 1 for a detector that is already fitted."""
    if not is_share(detector_best_episodes, zero_allowed=False):
        raise ValueError(f"detector_best_episodes must be in (0, 1] (1: every episode), got {detector_best_episodes!r}")
    if fitted_detector and detector_best_episodes < 1:
        raise ValueError(
            f"detector_best_episodes={detector_best_episodes!r} chooses the pairs a detector given by name is fitted on; "
            "this model is given a fitted detector: fit it on those pairs yourself, or leave detector_best_episodes at 1"
        )


def _check_penalties(
    actor_penalty: float, actor_penalty_floor: float | None, target_penalty: float, target_penalty_clip: float
) -> None:
    """Refuse penalty strengths that are not finite numbers >= 0, a floor or a clip that is not a finite number."""
    for name, value in (("actor_penalty", actor_penalty), ("target_penalty", target_penalty)):
        if not (is_finite_number(value) and value >= 0):
            raise ValueError(f"{name} must be a finite number >= 0 (0 turns the penalty off), got {value!r}")
    if actor_penalty_floor is not None and not is_finite_number(actor_penalty_floor):
        raise ValueError(f"actor_penalty_floor must be a finite number or None (unbounded), got {actor_penalty_floor!r}")
    if actor_penalty_floor is not None and actor_penalty == 0:
        raise ValueError(
            f"actor_penalty_floor={actor_penalty_floor!r} bounds the actor penalty, which is off: set actor_penalty > 0, "
            "or leave the floor at None"
        )
    if not (is_finite_number(target_penalty_clip) and target_penalty_clip > 0):
        raise ValueError(f"target_penalty_clip must be a finite number > 0, got {target_penalty_clip!r}")
