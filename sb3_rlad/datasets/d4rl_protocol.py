"""D4RL's dataset recipe (random, medium, medium-replay, expert, medium-expert) for any Gymnasium env."""

import re
import warnings
from collections.abc import Sequence
from functools import cached_property
from pathlib import Path

import gymnasium as gym
import minari
from minari.data_collector import EpisodeBuffer

from sb3_rlad.common.env_util import make_env
from sb3_rlad.common.reference_scores import ReferenceScores, d4rl_reference_scores
from sb3_rlad.datasets.online import Checkpoint, OnlineRun, OnlineRunConfig
from sb3_rlad.datasets.writing import (
    DatasetInfo,
    collect_episodes,
    collect_random_episodes,
    dataset_exists,
    episodes_from_transitions,
    mean_return,
    seeded_rng,
    write_combination,
    write_episodes,
)

LEVELS = ("random", "medium", "medium-replay", "expert", "medium-expert")
ONLINE_ALGORITHM = "SB3 SAC (default hyperparameters)"


def env_short_name(env_id: str) -> str:
    """
    The env part of a dataset id: lower case, without version and without the ``AdroitHand`` prefix.

    :param env_id: Gymnasium env id (``"Hopper-v5"``, ``"AdroitHandPen-v1"``)
    :return: The slug (``"hopper"``, ``"pen"``)
    """
    name = re.sub(r"-v\d+$", "", env_id).removeprefix("AdroitHand")
    return name.replace("/", "-").lower()


def dataset_id(namespace: str, env_id: str, level: str) -> str:
    """
    :param namespace: Minari namespace (``"mini-d4rl"``)
    :param env_id: Gymnasium env id
    :param level: One of :data:`LEVELS`
    :return: ``<namespace>/<env-slug>/<level>-v0``
    """
    return f"{namespace}/{env_short_name(env_id)}/{level}-v0"


def medium_target_return(reference: ReferenceScores) -> float:
    """
    Evaluation return a checkpoint must reach to be the ``medium`` policy.

    D4RL's rule is a third of the expert reference return. Where the expert return is not positive
    (Pendulum's returns are all negative) a third of it would lie beyond the expert, so the target is then
    a third of the way from the random to the expert return.

    :param reference: Random (``min``) and expert (``max``) reference returns
    :return: The target return
    """
    if reference.max > 0:
        return reference.max / 3
    return reference.min + (reference.max - reference.min) / 3


def select_medium_checkpoint(checkpoints: Sequence[Checkpoint], target_return: float) -> Checkpoint:
    """
    The first checkpoint whose evaluation return reached ``target_return``, else (with a warning) the closest one.

    :param checkpoints: Checkpoints in training order
    :param target_return: See :func:`medium_target_return`
    :return: The medium checkpoint
    """
    for checkpoint in checkpoints:
        if checkpoint.eval_return >= target_return:
            return checkpoint
    closest = min(checkpoints, key=lambda checkpoint: abs(checkpoint.eval_return - target_return))
    warnings.warn(
        f"No checkpoint reached the medium target return {target_return:.1f}; "
        f"using the closest one (step {closest.step}, eval return {closest.eval_return:.1f})"
    )
    return closest


def build_d4rl_datasets(
    env_id: str,
    levels: Sequence[str],
    *,
    online_steps: int,
    dataset_steps: int,
    work_dir: str | Path,
    namespace: str = "sb3-rlad",
    seed: int = 0,
    eval_freq: int = 10_000,
    eval_episodes: int = 5,
    learning_starts: int = 10_000,
    overwrite: bool = False,
    verbose: int = 0,
) -> dict[str, minari.MinariDataset]:
    """
    Build D4RL-protocol Minari datasets ``<namespace>/<env-slug>/<level>-v0`` for one env.

    An online SB3 SAC (default hyperparameters) is trained for ``online_steps`` steps, evaluated and
    checkpointed every ``eval_freq`` steps in ``work_dir``; a rerun continues from its last checkpoint.
    Levels: ``random`` (uniform-random policy), ``medium`` (stochastic policy of the first checkpoint that
    reached :func:`medium_target_return`), ``medium-replay`` (every online transition up to that checkpoint,
    warm-up included), ``expert`` (stochastic policy of the best checkpoint), ``medium-expert`` (medium + expert,
    which are then built too). Datasets that already exist are loaded, not rebuilt, unless ``overwrite``.

    Reference scores: D4RL's published ones for the env family, else the random policy's mean return
    and the best checkpoint's evaluation return.

    :param env_id: Gymnasium env id with a Box action space (MuJoCo v5, Pendulum-v1, ``AdroitHand*-v1``)
    :param levels: Levels to build, from :data:`LEVELS`
    :param online_steps: Total online SAC steps
    :param dataset_steps: Steps of the random, medium and expert datasets (rounded up to whole episodes)
    :param work_dir: Folder of the online run (log, checkpoints, transitions)
    :param namespace: Minari namespace of the dataset ids
    :param seed: Seeds SAC, the envs and every rollout
    :param eval_freq: Online steps between evaluations/checkpoints
    :param eval_episodes: Deterministic episodes per evaluation
    :param learning_starts: Uniform-random warm-up steps of SAC
    :param overwrite: Rebuild datasets that already exist (the online run is still reused)
    :param verbose: 1 prints progress
    :return: The datasets by level
    """
    config = OnlineRunConfig(env_id, seed, learning_starts, eval_freq, eval_episodes)
    levels = _checked_levels(levels)
    _check_arguments(config, online_steps, dataset_steps)
    ids = {level: dataset_id(namespace, env_id, level) for level in levels}
    to_build = [level for level in levels if overwrite or not dataset_exists(ids[level])]
    reference = d4rl_reference_scores(env_id)
    run = OnlineRun(work_dir, config, verbose)
    if any(level != "random" for level in to_build) or (to_build and reference is None):
        run.train(online_steps)

    builder = _LevelBuilder(run, dataset_steps, reference, online_steps)
    datasets = {}
    for level in levels:
        if level in to_build:
            datasets[level] = builder.build(level, ids, overwrite)
            if verbose:
                print(f"wrote {ids[level]}: {datasets[level].total_episodes} episodes, {datasets[level].total_steps} steps")
        else:
            datasets[level] = minari.load_dataset(ids[level])
    return datasets


class _LevelBuilder:
    """Episodes and metadata of each level, from one finished online run."""

    def __init__(self, run: OnlineRun, dataset_steps: int, reference: ReferenceScores | None, online_steps: int) -> None:
        self.run = run
        self.env_id = run.config.env_id
        self.seed = run.config.seed
        self.dataset_steps = dataset_steps
        self.online_steps = online_steps
        self.checkpoints = [checkpoint for checkpoint in run.checkpoints if checkpoint.step <= online_steps]
        self._random_episodes: list[EpisodeBuffer] | None = None
        self._d4rl_reference = reference

    def build(self, level: str, ids: dict[str, str], overwrite: bool) -> minari.MinariDataset:
        """
        :param level: One of :data:`LEVELS`
        :param ids: Dataset id of each level (medium-expert reads those of medium and expert)
        :param overwrite: Replace an existing dataset
        :return: The written dataset
        """
        if level == "medium-expert":
            parts = [minari.load_dataset(ids["medium"]), minari.load_dataset(ids["expert"])]
            description = f"{ids['medium']} followed by {ids['expert']}"
            return write_combination(ids[level], parts, self._info(ONLINE_ALGORITHM, description), overwrite)
        if level == "random":
            episodes = self.random_episodes()
            info = self._info("uniform random policy", f"{self.env_id}, uniform-random actions, seed {self.seed}")
        elif level == "medium-replay":
            medium = self.medium_checkpoint()
            episodes = episodes_from_transitions(**self.run.transitions(medium.step))
            info = self._info(ONLINE_ALGORITHM, f"every online transition of steps 0-{medium.step} ({self._describe(medium)})")
        else:
            checkpoint = self.medium_checkpoint() if level == "medium" else self.expert_checkpoint()
            episodes = self._policy_episodes(checkpoint, level)
            info = self._info(ONLINE_ALGORITHM, f"stochastic policy of the {self._describe(checkpoint)}")
        return write_episodes(ids[level], episodes, info, overwrite)

    def random_episodes(self) -> list[EpisodeBuffer]:
        """:return: The random level's episodes (collected once)"""
        if self._random_episodes is None:
            env = make_env(self.env_id)
            try:
                self._random_episodes = collect_random_episodes(env, self.dataset_steps, self.seed)
            finally:
                env.close()
        return self._random_episodes

    def medium_checkpoint(self) -> Checkpoint:
        """:return: The checkpoint of the medium policy"""
        return select_medium_checkpoint(self._checkpoints(), medium_target_return(self.reference))

    def expert_checkpoint(self) -> Checkpoint:
        """:return: The checkpoint with the best evaluation return (the first of equals)"""
        return max(self._checkpoints(), key=lambda checkpoint: checkpoint.eval_return)

    def _checkpoints(self) -> list[Checkpoint]:
        if not self.checkpoints:
            raise ValueError(
                f"The online run in {self.run.work_dir} has no checkpoint within online_steps={self.online_steps} "
                f"(its first is at step {self.run.checkpoints[0].step}); use a larger online_steps or another work dir"
            )
        return self.checkpoints

    @cached_property
    def reference(self) -> ReferenceScores:
        """:return: D4RL's reference scores, else the random mean return and the best checkpoint's eval return"""
        if self._d4rl_reference is not None:
            return self._d4rl_reference
        return ReferenceScores(
            mean_return(self.random_episodes()),
            self.expert_checkpoint().eval_return,
            "random-policy mean return / best checkpoint eval return",
        )

    def _policy_episodes(self, checkpoint: Checkpoint, level: str) -> list[EpisodeBuffer]:
        model = self.run.load_model(checkpoint)
        model.set_random_seed(int(seeded_rng(self.seed, f"{level}-policy").integers(2**31)))
        env = make_env(self.env_id)
        try:
            return collect_episodes(
                env, lambda obs: model.predict(obs, deterministic=False)[0], self.dataset_steps, seeded_rng(self.seed, level)
            )
        finally:
            env.close()

    def _info(self, algorithm_name: str, description: str) -> DatasetInfo:
        return DatasetInfo(
            env_id=self.env_id,
            ref_min_score=self.reference.min,
            ref_max_score=self.reference.max,
            algorithm_name=algorithm_name,
            description=f"{description}; reference scores: {self.reference.source}",
        )

    def _describe(self, checkpoint: Checkpoint) -> str:
        return f"checkpoint at {checkpoint.step} online steps (eval return {checkpoint.eval_return:.1f})"


def _checked_levels(levels: Sequence[str]) -> list[str]:
    """The requested levels in :data:`LEVELS` order, with medium and expert added for medium-expert."""
    if isinstance(levels, str) or not levels:
        raise ValueError(f"levels must be a non-empty list of levels from {LEVELS}, got {levels!r}")
    unknown = [level for level in levels if level not in LEVELS]
    if unknown:
        raise ValueError(f"Unknown level(s) {unknown}; known levels: {', '.join(LEVELS)}")
    wanted = set(levels) | ({"medium", "expert"} if "medium-expert" in levels else set())
    return [level for level in LEVELS if level in wanted]


def _check_arguments(config: OnlineRunConfig, online_steps: int, dataset_steps: int) -> None:
    minimums = {
        "online_steps": (online_steps, 1),
        "dataset_steps": (dataset_steps, 1),
        "eval_freq": (config.eval_freq, 1),
        "eval_episodes": (config.eval_episodes, 1),
        "learning_starts": (config.learning_starts, 0),
    }
    for name, (value, minimum) in minimums.items():
        if value < minimum:
            raise ValueError(f"{name} must be at least {minimum}, got {value}")
    try:
        env = make_env(config.env_id)
    except gym.error.Error as error:
        raise ValueError(f"Unknown env id '{config.env_id}': {error}") from error
    action_space = env.action_space
    env.close()
    if not isinstance(action_space, gym.spaces.Box):
        raise ValueError(f"env_id '{config.env_id}': SAC needs a Box action space, got {action_space}")
