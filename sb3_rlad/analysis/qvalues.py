"""
Q-values of trained models in the env's own units, the ``Q*`` proxy, and ``Q_difference = Q - Q*`` (paper section 5.1).

Everything here takes (s, a) pairs as the environment emits and receives them: raw observations and
actions within the action space's bounds. Each model's :class:`QFunction` converts them to what its
critic saw in training (the dataset's observation transforms, SB3's actions rescaled to [-1, 1]) and
converts the critic's output back to the dataset's reward units, so models trained on differently
transformed data and a ``Q*`` proxy with its own action space are compared on equal terms.
"""

import importlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
import pandas as pd
import torch as th
from gymnasium import spaces
from stable_baselines3 import SAC
from stable_baselines3.common.base_class import BaseAlgorithm

from sb3_rlad.common.offline import OfflineAlgorithm
from sb3_rlad.common.offline_buffer import DatasetTransforms, OfflineReplayBuffer
from sb3_rlad.common.safe_load import load_pickled
from sb3_rlad.datasets.online import OnlineRun, OnlineRunConfig
from sb3_rlad.datasets.writing import seeded_rng
from sb3_rlad.rlad import RLADMixin
from sb3_rlad.zoo.algos import ALGOS

Reduction = Literal["min", "mean"]
# Pairs per forward pass of a critic
BATCH_SIZE = 65_536
SUMMARY_COLUMNS = [
    "n",
    "mean_q",
    "mean_q_star",
    "mean_q_difference",
    "mean_abs_q_difference",
    "frac_overestimated",
    "mean_weight",
]


@dataclass(frozen=True)
class StateActionSet:
    """
    A set of (s, a) pairs in the env's own units (D, D_ood, a grid ...).

    :param name: Name of the set in tables and figures ("D", "D_ood")
    :param observations: Raw observations, shape (n, obs_dim)
    :param actions: Actions within the action space's bounds, shape (n, action_dim)
    """

    name: str
    observations: np.ndarray
    actions: np.ndarray

    def __post_init__(self) -> None:
        if self.observations.ndim != 2 or self.actions.ndim != 2 or len(self.observations) != len(self.actions):
            raise ValueError(
                f"StateActionSet {self.name!r} needs observations (n, obs_dim) and actions (n, action_dim), "
                f"got {self.observations.shape} and {self.actions.shape}"
            )

    def __len__(self) -> int:
        return len(self.observations)


def scale_actions(actions: np.ndarray, action_space: spaces.Box) -> np.ndarray:
    """
    :param actions: Actions within the bounds of ``action_space``
    :param action_space: A bounded Box
    :return: The actions rescaled to [-1, 1], as SB3's ``policy.scale_action`` does
    """
    low, high = action_space.low, action_space.high
    return (2.0 * (actions - low) / (high - low) - 1.0).astype(np.float32)


def unscale_actions(scaled_actions: np.ndarray, action_space: spaces.Box) -> np.ndarray:
    """
    :param scaled_actions: Actions in [-1, 1]
    :param action_space: A bounded Box
    :return: The actions in the bounds of ``action_space`` (the inverse of :func:`scale_actions`)
    """
    low, high = action_space.low, action_space.high
    return (low + 0.5 * (scaled_actions + 1.0) * (high - low)).astype(np.float32)


def dataset_pairs(
    buffer: OfflineReplayBuffer,
    n_samples: int | None = None,
    seed: int = 0,
    name: str = "D",
    before_termination: int | None = None,
) -> StateActionSet:
    """
    The dataset's (s, a) pairs in the env's own units.

    :param buffer: A dataset loaded without observation transforms (raw observations)
    :param n_samples: Pairs drawn uniformly without replacement (None or more than the dataset: all of them)
    :param seed: Seed of the draw
    :param name: Name of the set
    :param before_termination: Only the pairs at most this many steps before the terminal transition of an
        episode that ends in a termination (the terminal transition counts as 1; truncated episodes give none)
    :return: The pairs
    """
    if buffer.transforms.obs_mean is not None:
        raise ValueError(f"Dataset {buffer.dataset_name} was loaded with normalize_observations: load it without transforms")
    observations = buffer.observations.cpu().numpy()
    actions = unscale_actions(buffer.actions.cpu().numpy(), buffer.action_space)
    rows = np.arange(len(observations))
    if before_termination is not None:
        if before_termination < 1:
            raise ValueError(f"before_termination must be at least 1 step, got {before_termination}")
        rows = rows[steps_to_termination(buffer) <= before_termination]
    if n_samples is not None and n_samples < len(rows):
        rows = np.sort(seeded_rng(seed, "dataset-pairs").choice(rows, n_samples, replace=False))
    return StateActionSet(name, observations[rows], actions[rows])


def steps_to_termination(buffer: OfflineReplayBuffer) -> np.ndarray:
    """
    :param buffer: A dataset
    :return: For every transition, the steps to its episode's terminal transition (1 on it), ``inf`` in an
        episode that is truncated rather than terminated; shape (n,)
    """
    lengths = buffer.stats.episode_lengths
    ends = np.cumsum(lengths)
    terminated = buffer.dones.cpu().numpy()[ends - 1, 0] > 0
    steps = np.repeat(ends, lengths) - np.arange(int(ends[-1]))
    return np.where(np.repeat(terminated, lengths), steps, np.inf)


class QFunction:
    """
    The Q-function of a trained SB3 actor-critic model on (s, a) pairs in the env's own units.

    ``Q(s, a)`` is the ``reduce`` (default: the minimum, the value SAC's actor maximizes and its target
    bootstraps from) over the critic's Q-networks of ``critic(obs, scaled actions)``, with observations
    transformed as in the model's dataset and the result divided by its ``reward_scale``. A distributional
    critic (TQC: quantiles per network) counts each network's quantile mean.

    :param model: An SB3 model with a ``critic`` (SAC, TD3, TQC, CrossQ, their offline and RLAD
        variants, CQL, ...): an online SB3 SAC serves as the ``Q*`` proxy
    :param reduce: ``"min"`` or ``"mean"`` over the critic's Q-networks
    """

    def __init__(self, model: BaseAlgorithm, reduce: Reduction = "min") -> None:
        if reduce not in ("min", "mean"):
            raise ValueError(f"reduce must be 'min' or 'mean', got {reduce!r}")
        if getattr(model, "critic", None) is None:
            raise ValueError(f"{type(model).__name__} has no critic: Q-values need an actor-critic model (SAC, TD3, CQL, ...)")
        if not isinstance(model.action_space, spaces.Box) or not isinstance(model.observation_space, spaces.Box):
            raise ValueError(f"{type(model).__name__} needs Box observation and action spaces for the Q analysis")
        self.model = model
        self.reduce = reduce
        self.transforms = DatasetTransforms.from_dict(getattr(model, "dataset_transforms", None) or {})
        if self.transforms.reward_bias != 0.0:
            raise ValueError(
                f"{type(model).__name__} was trained with reward_bias={self.transforms.reward_bias:g}: its Q-values "
                "cannot be mapped back to the dataset's reward units exactly"
            )
        model.policy.set_training_mode(False)

    @property
    def weighted(self) -> bool:
        """:return: Whether the model weights its losses with a detector (an RLAD model), so :meth:`weights` exists"""
        return isinstance(self.model, RLADMixin) and self.model.uses_detector and self.model.detector is not None

    def model_inputs(self, observations: np.ndarray, actions: np.ndarray) -> tuple[th.Tensor, th.Tensor]:
        """
        :param observations: Raw observations, shape (n, obs_dim)
        :param actions: Actions within the action space's bounds, shape (n, action_dim)
        :return: The critic's inputs: transformed observations and actions rescaled to [-1, 1], on the model's device
        """
        obs = self.model_observations(observations)
        action_shape = self.model.action_space.shape
        if actions.shape != (len(observations), *action_shape):  # type: ignore[misc]
            raise ValueError(
                f"actions must have shape ({len(observations)}, *{action_shape}) for this model, got {actions.shape}"
            )
        scaled = scale_actions(actions, self.model.action_space)  # type: ignore[arg-type]
        return obs, th.as_tensor(scaled, dtype=th.float32, device=self.model.device)

    def model_observations(self, observations: np.ndarray) -> th.Tensor:
        """
        :param observations: Raw observations, shape (n, obs_dim)
        :return: The observations transformed as in the model's dataset, on the model's device
        """
        obs_shape = self.model.observation_space.shape
        if observations.ndim != 2 or observations.shape[1:] != obs_shape:
            raise ValueError(f"observations must have shape (n, *{obs_shape}) for this model, got {observations.shape}")
        return th.as_tensor(self.transforms.normalize_obs(observations), dtype=th.float32, device=self.model.device)

    @th.no_grad()
    def __call__(self, observations: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """
        :param observations: Raw observations, shape (n, obs_dim)
        :param actions: Actions within the action space's bounds, shape (n, action_dim)
        :return: Q(s, a) in the dataset's reward units, shape (n,)
        """
        obs, scaled = self.model_inputs(observations, actions)
        chunks = [self._q_values(o, a) for o, a in zip(obs.split(BATCH_SIZE), scaled.split(BATCH_SIZE), strict=True)]
        return (th.cat(chunks) / self.transforms.reward_scale).cpu().numpy().astype(np.float64)

    def _q_values(self, obs: th.Tensor, actions: th.Tensor) -> th.Tensor:
        output = self.model.critic(obs, actions)  # type: ignore[attr-defined]
        if isinstance(output, tuple | list):
            per_network = th.cat(output, dim=1)
        elif output.ndim == 3:  # (n, networks, quantiles)
            per_network = output.mean(dim=2)
        else:
            per_network = output
        return per_network.min(dim=1).values if self.reduce == "min" else per_network.mean(dim=1)

    @th.no_grad()
    def policy_actions(self, observations: np.ndarray) -> np.ndarray:
        """
        :param observations: Raw observations, shape (n, obs_dim)
        :return: The model's deterministic (greedy) actions within the action space's bounds, shape (n, action_dim)
        """
        obs = self.model_observations(observations)
        chunks = [self.model.policy._predict(chunk, deterministic=True) for chunk in obs.split(BATCH_SIZE)]
        scaled = th.cat(chunks).clamp(-1.0, 1.0).cpu().numpy()
        return unscale_actions(scaled, self.model.action_space)  # type: ignore[arg-type]

    @th.no_grad()
    def weights(self, observations: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """
        The RLAD weight f(score(s, a)) of the model's detector, as its losses use it.

        :param observations: Raw observations, shape (n, obs_dim)
        :param actions: Actions within the action space's bounds, shape (n, action_dim)
        :return: Weights, shape (n,)
        """
        if not self.weighted:
            raise ValueError(f"{type(self.model).__name__} has no detector weighting: only an RLAD model has weights")
        assert isinstance(self.model, RLADMixin)
        obs, scaled = self.model_inputs(observations, actions)
        return self.model.sample_weights(obs, scaled).cpu().numpy().astype(np.float64)


def algorithm_class(algo: str) -> type[BaseAlgorithm]:
    """
    :param algo: A name of the train CLI's registry (``rlad_sac``, ``sac``, ...) or a dotted class path
        (``sb3_rlad.cql.CQL``, ``stable_baselines3.SAC``)
    :return: The class
    """
    if algo in ALGOS:
        return ALGOS[algo]
    module_name, _, class_name = algo.rpartition(".")
    if not module_name:
        raise ValueError(f"Unknown algorithm {algo!r}: use one of {', '.join(ALGOS)} or a dotted class path (module.Class)")
    try:
        cls = getattr(importlib.import_module(module_name), class_name)
    except (ImportError, AttributeError) as error:
        raise ValueError(f"Cannot import the algorithm class {algo!r}: {error}") from error
    if not (isinstance(cls, type) and issubclass(cls, BaseAlgorithm)):
        raise ValueError(f"{algo!r} is not an SB3 algorithm class")
    return cls


def load_model(algo: str, path: str | Path, device: str = "cpu", trusted: bool = False) -> BaseAlgorithm:
    """
    :param algo: See :func:`algorithm_class`
    :param path: The model's zip (an RLAD model needs its ``.detector.pt`` next to it)
    :param device: Torch device
    :param trusted: Unpickle the zip's objects: needed for a zip that sb3-rlad did not write and for a class from
        outside sb3-rlad (SB3's own ``load()`` always unpickles); only for files you trust
    :return: The model, without dataset or env
    """
    if not Path(path).is_file():
        raise FileNotFoundError(f"No model file {path}")
    cls = algorithm_class(algo)
    if issubclass(cls, OfflineAlgorithm):
        return cls.load(path, device=device, trusted=trusted)
    return load_pickled(cls, path, device, trusted)


def load_qstar(path: str | Path, device: str = "cpu", trusted: bool = False) -> SAC:
    """
    :param path: Zip of an online SB3 SAC agent (for instance one that :func:`train_qstar` wrote)
    :param device: Torch device
    :param trusted: Must be True: SB3's ``SAC.load()`` unpickles the zip, so only load files you trust
    :return: The agent, whose critic is the ``Q*`` proxy
    """
    if not Path(path).is_file():
        raise FileNotFoundError(f"No Q* proxy file {path}")
    return load_pickled(SAC, path, device, trusted)


def train_qstar(
    env_id: str,
    online_steps: int,
    work_dir: str | Path,
    seed: int = 0,
    eval_freq: int = 5_000,
    learning_starts: int = 1_000,
    verbose: int = 1,
) -> Path:
    """
    Train (or resume) an online SB3 SAC with default hyperparameters, the dataset builder's run.

    :param env_id: Gymnasium env id of the dataset
    :param online_steps: Env steps of the run
    :param work_dir: Folder of the resumable run (checkpoints, log, transitions)
    :param seed: Seed of SAC and the envs
    :param eval_freq: Steps between evaluations (each writes a checkpoint)
    :param learning_starts: Uniform-random warm-up steps
    :param verbose: 1 prints each evaluation
    :return: The zip of the final checkpoint, the ``Q*`` proxy
    """
    config = OnlineRunConfig(env_id, seed, learning_starts, eval_freq, eval_episodes=5)
    run = OnlineRun(work_dir, config, verbose=verbose)
    run.train(online_steps)
    return Path(work_dir) / run.checkpoints[-1].model_file


def q_difference_table(
    q_functions: Mapping[str, QFunction],
    q_star: QFunction,
    sets: Sequence[StateActionSet],
    reference_weights: str | None = None,
) -> pd.DataFrame:
    """
    ``Q_difference(s, a) = Q(s, a) - Q*(s, a)`` of every model on every set, with each pair's RLAD weight.

    :param q_functions: The models by label
    :param q_star: The ``Q*`` proxy
    :param sets: The sets (D, D_ood)
    :param reference_weights: Label of the RLAD model whose weights the models without a detector get
        (CQL, offline SAC); None: the first RLAD model's; with no RLAD model the weight column is NaN
    :return: One row per model, set and pair: ``model, set, q, q_star, q_difference, weight, weight_source``
    """
    reference = reference_weights or next((label for label, q in q_functions.items() if q.weighted), None)
    if reference is not None and (reference not in q_functions or not q_functions[reference].weighted):
        raise ValueError(f"reference_weights={reference!r} names no RLAD model among {list(q_functions)}")
    frames = []
    for pairs in sets:
        q_star_values = q_star(pairs.observations, pairs.actions)
        weights = {
            label: q_function.weights(pairs.observations, pairs.actions)
            for label, q_function in q_functions.items()
            if q_function.weighted
        }
        for label, q_function in q_functions.items():
            source = label if q_function.weighted else reference
            q_values = q_function(pairs.observations, pairs.actions)
            frames.append(
                pd.DataFrame(
                    {
                        "model": label,
                        "set": pairs.name,
                        "q": q_values,
                        "q_star": q_star_values,
                        "q_difference": q_values - q_star_values,
                        "weight": np.full(len(pairs), np.nan) if source is None else weights[source],
                        "weight_source": source or "",
                    }
                )
            )
    return pd.concat(frames, ignore_index=True)


def summary_table(table: pd.DataFrame) -> pd.DataFrame:
    """
    :param table: Output of :func:`q_difference_table`
    :return: Per model and set (in order of appearance): ``n``, means of Q, ``Q*`` and Q_difference, mean
        ``|Q_difference|``, fraction of pairs with ``Q > Q*`` (overestimated), mean weight
    """
    grouped = table.groupby(["model", "set"], sort=False)
    summary = pd.DataFrame(
        {
            "n": grouped.size(),
            "mean_q": grouped["q"].mean(),
            "mean_q_star": grouped["q_star"].mean(),
            "mean_q_difference": grouped["q_difference"].mean(),
            "mean_abs_q_difference": grouped["q_difference"].apply(lambda values: values.abs().mean()),
            "frac_overestimated": grouped["q_difference"].apply(lambda values: (values > 0).mean()),
            "mean_weight": grouped["weight"].mean(),
        }
    )
    return summary[SUMMARY_COLUMNS]


def summary_markdown(summary: pd.DataFrame) -> str:
    """
    :param summary: A table indexed by (model, set) with an ``n`` column, such as the output of
        :func:`summary_table`
    :return: The table in markdown, one row per model and set: counts as integers, fractions to 3 significant
        digits, the rest to 2 decimals
    """
    header = ["model", "set", *summary.columns]
    lines = ["| " + " | ".join(header) + " |", "|---" * len(header) + "|"]
    for (model, set_name), row in summary.iterrows():
        cells = [_markdown_cell(column, row[column]) for column in summary.columns]
        lines.append(f"| {model} | {set_name} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _markdown_cell(column: str, value: float) -> str:
    if column == "n":
        return f"{int(value)}"
    return f"{value:.3g}" if column.startswith("frac") else f"{value:.2f}"
