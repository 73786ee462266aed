"""Evaluation of offline models with D4RL normalized scores."""

import os
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback, EvalCallback
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.type_aliases import GymEnv

from sb3_rlad.common.env_util import MAX_EPISODE_STEPS
from sb3_rlad.common.files import FileContentError, atomic_path, read_npz
from sb3_rlad.common.mixed_buffer import MixedReplayBuffer
from sb3_rlad.common.offline_buffer import OfflineReplayBuffer
from sb3_rlad.common.reference_scores import ReferenceScores

# The most bytes an evaluations.npz may hold (10,000 evaluations of 100 episodes hold 24 MB)
MAX_EVALUATIONS_BYTES = 2**28
# The arrays of an evaluations.npz, one row per evaluation: one value each, then one value per episode
EVALUATION_STEPS = ("timesteps", "online_timesteps")
EVALUATION_EPISODES = ("results", "ep_lengths", "normalized_scores")


class EvaluationBudgetError(RuntimeError):
    """An evaluation episode ran past its step budget: the evaluation env never ends its episodes."""


class OfflineEvalCallback(EvalCallback):
    """
    ``EvalCallback`` that also reports D4RL normalized scores (x100) of the dataset's env.

    Every ``eval_freq`` gradient steps, and at the end of training when the last step was not evaluated, it runs
    ``n_eval_episodes`` episodes (deterministic by default: the D4RL / CORL protocol is 10 episodes every 5,000
    steps), logs ``eval/mean_reward``,
    ``eval/normalized_score`` and ``eval/best_normalized_score``, keeps the ``last_*`` and
    ``best_*`` values, saves the best model and writes ``evaluations.npz`` (SB3's ``timesteps``,
    ``results``, ``ep_lengths`` plus ``normalized_scores`` and ``online_timesteps``, the environment steps of
    fine-tuning before each evaluation: 0 for those of the offline phase) atomically, so an interrupted run never
    leaves a half-written file. Works with ``StopTrainingOnNoModelImprovement`` and the other
    callbacks that SB3's ``EvalCallback`` accepts.

    :param eval_env: The environment to evaluate in, or an ``OfflineReplayBuffer``: its own env and its reference
        scores
    :param reference_scores: Reference returns; default: those of ``eval_env`` when it is a buffer,
        else those of the model's dataset
    :param n_eval_episodes: Episodes per evaluation
    :param eval_freq: Gradient steps between evaluations
    :param log_path: Folder of ``evaluations.npz`` (None: no file)
    :param best_model_save_path: Folder of ``best_model.zip`` (None: not saved)
    :param deterministic: Whether to use deterministic actions
    :param callback_on_new_best: Callback to trigger on a new best model
    :param callback_after_eval: Callback to trigger after every evaluation
    :param verbose: Verbosity level: 0 no output, 1 a line per evaluation
    :param warn: Passed to ``evaluate_policy`` (warns when the env is not wrapped in a Monitor)
    :param max_episode_steps: Step budget of an evaluation episode: one that runs longer raises an
        :class:`EvaluationBudgetError` (an env that never ends its episodes would make the evaluation run for
        ever; a buffer's own env ends them at its time limit, see :meth:`~sb3_rlad.OfflineReplayBuffer.make_env`)
    """

    def __init__(
        self,
        eval_env: GymEnv | OfflineReplayBuffer,
        *,
        reference_scores: ReferenceScores | None = None,
        n_eval_episodes: int = 10,
        eval_freq: int = 5000,
        log_path: str | None = None,
        best_model_save_path: str | None = None,
        deterministic: bool = True,
        callback_on_new_best: BaseCallback | None = None,
        callback_after_eval: BaseCallback | None = None,
        verbose: int = 1,
        warn: bool = True,
        max_episode_steps: int = MAX_EPISODE_STEPS,
    ):
        if isinstance(eval_env, OfflineReplayBuffer):
            reference_scores = reference_scores or eval_env.reference_scores
            eval_env = Monitor(eval_env.make_env())
        super().__init__(
            eval_env,
            callback_on_new_best=callback_on_new_best,
            callback_after_eval=callback_after_eval,
            n_eval_episodes=n_eval_episodes,
            eval_freq=eval_freq,
            log_path=log_path,
            best_model_save_path=best_model_save_path,
            deterministic=deterministic,
            verbose=verbose,
            warn=warn,
        )
        self.reference_scores = reference_scores
        self.max_episode_steps = max_episode_steps
        self.evaluations_normalized: list[list[float]] = []
        self.evaluations_online: list[int] = []
        self.last_normalized_score = -np.inf
        self.best_normalized_score = -np.inf

    def restore_evaluations(self, path: str, until: int) -> None:
        """
        Continue the evaluation history of an interrupted run: keep its evaluations up to gradient step
        ``until`` (the checkpoint it resumes from), with their last and best scores.

        :param path: The run's ``evaluations.npz``
        :param until: The gradient step the run continues from
        :raise FileContentError: For a file that is not an ``evaluations.npz`` (:func:`read_evaluations`)
        """
        evaluations = read_evaluations(path)
        keep = evaluations["timesteps"] <= until
        self.evaluations_timesteps = evaluations["timesteps"][keep].tolist()
        self.evaluations_results = evaluations["results"][keep].tolist()
        self.evaluations_length = evaluations["ep_lengths"][keep].tolist()
        self.evaluations_normalized = evaluations["normalized_scores"][keep].tolist()
        self.evaluations_online = evaluations["online_timesteps"][keep].tolist()
        if self.evaluations_timesteps:
            mean_rewards = np.mean(self.evaluations_results, axis=1)
            mean_scores = np.mean(self.evaluations_normalized, axis=1)
            best = int(np.argmax(mean_rewards))
            self.last_mean_reward, self.last_normalized_score = float(mean_rewards[-1]), float(mean_scores[-1])
            self.best_mean_reward, self.best_normalized_score = float(mean_rewards[best]), float(mean_scores[best])

    def _init_callback(self) -> None:
        super()._init_callback()
        if self.reference_scores is None:
            dataset = getattr(self.model, "replay_buffer", None)
            if isinstance(dataset, MixedReplayBuffer):
                dataset = dataset.dataset
            self.reference_scores = dataset.reference_scores if isinstance(dataset, OfflineReplayBuffer) else None
        if self.reference_scores is None:
            raise ValueError("OfflineEvalCallback needs reference scores: the dataset has none, pass reference_scores=")

    def _on_step(self) -> bool:
        if self.eval_freq <= 0 or self.n_calls % self.eval_freq != 0:
            return True
        return self._evaluate()

    def _on_training_end(self) -> None:
        # The final model is always evaluated, also when eval_freq exceeds the run's steps
        last = self.evaluations_timesteps[-1] if self.evaluations_timesteps else None
        if self.eval_freq > 0 and self.num_timesteps > 0 and last != self.num_timesteps:
            self._evaluate()

    def _evaluate(self) -> bool:
        """Run one evaluation, record and save it; :return: Whether training continues"""
        assert self.reference_scores is not None
        check_divergence = getattr(self.model, "check_divergence", None)
        if check_divergence is not None:  # a diverged model is not evaluated: the error names the bad step
            check_divergence()
        returns, lengths = evaluate_policy(
            self.model,
            self.eval_env,
            n_eval_episodes=self.n_eval_episodes,
            deterministic=self.deterministic,
            return_episode_rewards=True,
            warn=self.warn,
            callback=self._check_episode_budget,
        )
        assert isinstance(returns, list) and isinstance(lengths, list)
        scores = np.atleast_1d(self.reference_scores.normalize(np.asarray(returns)))
        self.evaluations_timesteps.append(self.num_timesteps)
        self.evaluations_results.append(returns)
        self.evaluations_length.append(lengths)
        self.evaluations_normalized.append(scores.tolist())
        self.evaluations_online.append(int(getattr(self.model, "online_timesteps", 0)))
        if self.log_path is not None:
            self._save_evaluations()

        self.last_mean_reward = float(np.mean(returns))
        self.last_normalized_score = float(np.mean(scores))
        is_new_best = self.last_mean_reward > self.best_mean_reward
        if is_new_best:
            self.best_mean_reward = self.last_mean_reward
            self.best_normalized_score = self.last_normalized_score
        self._log_evaluation(returns, lengths)

        continue_training = True
        if is_new_best:
            if self.best_model_save_path is not None:
                self.model.save(os.path.join(self.best_model_save_path, "best_model"))
            if self.callback_on_new_best is not None:
                continue_training = self.callback_on_new_best.on_step()
        if self.callback is not None:
            continue_training = continue_training and self._on_event()
        return continue_training

    def _check_episode_budget(self, local_variables: dict[str, Any], _: dict[str, Any]) -> None:
        """``evaluate_policy``'s callback after each step of each env: refuse an episode longer than the budget."""
        if local_variables["current_lengths"][local_variables["i"]] > self.max_episode_steps:
            raise EvaluationBudgetError(
                f"An evaluation episode ran {self.max_episode_steps:,} steps (max_episode_steps) without ending: the "
                "evaluation env never ends its episodes; give it a time limit (gymnasium's TimeLimit)"
            )

    def _log_evaluation(self, returns: list[float], lengths: list[int]) -> None:
        if self.verbose >= 1:
            print(
                f"Eval num_timesteps={self.num_timesteps}, episode_reward={np.mean(returns):.2f} +/- {np.std(returns):.2f}, "
                f"normalized score {self.last_normalized_score:.1f} (best {self.best_normalized_score:.1f})"
            )
        self.logger.record("eval/mean_reward", self.last_mean_reward)
        self.logger.record("eval/mean_ep_length", float(np.mean(lengths)))
        self.logger.record("eval/normalized_score", self.last_normalized_score)
        self.logger.record("eval/best_normalized_score", self.best_normalized_score)
        self.logger.record("time/total_timesteps", self.num_timesteps, exclude="tensorboard")
        self.logger.dump(self.num_timesteps)

    def _save_evaluations(self) -> None:
        assert self.log_path is not None
        arrays: dict[str, Any] = {
            "timesteps": np.asarray(self.evaluations_timesteps),
            "results": np.asarray(self.evaluations_results),
            "ep_lengths": np.asarray(self.evaluations_length),
            "normalized_scores": np.asarray(self.evaluations_normalized),
            "online_timesteps": np.asarray(self.evaluations_online, dtype=np.int64),
        }
        with atomic_path(f"{self.log_path}.npz") as partial:
            np.savez(partial, **arrays)


def read_evaluations(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """
    :param path: An ``evaluations.npz`` of :class:`OfflineEvalCallback`
    :return: Its arrays, one row per evaluation: ``timesteps`` and ``online_timesteps`` (zeros in a file written
        before fine-tuning was recorded) of shape (n,), ``results``, ``ep_lengths`` and ``normalized_scores`` of
        shape (n, episodes)
    :raise FileContentError: For a file of other arrays, or beyond :data:`MAX_EVALUATIONS_BYTES`
    """
    arrays = read_npz(path, MAX_EVALUATIONS_BYTES)
    missing = [key for key in ("timesteps", *EVALUATION_EPISODES) if key not in arrays]
    if missing:
        raise FileContentError(f"{path} lacks {', '.join(missing)}: it is not an evaluations.npz")
    n_evaluations = arrays["timesteps"].size
    n_episodes = arrays["results"].size // max(n_evaluations, 1)
    arrays.setdefault("online_timesteps", np.zeros(n_evaluations, np.int64))
    for key in (*EVALUATION_STEPS, *EVALUATION_EPISODES):
        expected = (n_evaluations,) if key in EVALUATION_STEPS else (n_evaluations, n_episodes)
        if arrays[key].shape != expected or arrays[key].dtype.kind not in "iuf":
            raise FileContentError(
                f"{path}: {key!r} holds {arrays[key].dtype} of shape {arrays[key].shape}, expected numbers of shape "
                f"{expected} (one row per evaluation)"
            )
    return arrays
