"""The resumable online SAC run that the D4RL-protocol datasets are drawn from."""

import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from gymnasium import spaces
from stable_baselines3 import SAC
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv

from sb3_rlad.common.env_util import make_env
from sb3_rlad.common.files import atomic_path, write_text
from sb3_rlad.datasets.writing import seeded_rng

LOG_FILE = "online_log.json"
TRANSITIONS_FILE = "transitions.npz"
CHECKPOINT_DIR = "checkpoints"


@dataclass(frozen=True)
class OnlineRunConfig:
    """
    Settings that fix an online run; a work dir only ever holds one run, so a rerun must repeat them.

    :param env_id: Gymnasium env id
    :param seed: Seed of SAC, the training env and the evaluation env
    :param learning_starts: Uniform-random warm-up steps before SAC's first update
    :param eval_freq: Online steps between two evaluations (each one also writes a checkpoint)
    :param eval_episodes: Deterministic episodes per evaluation
    """

    env_id: str
    seed: int
    learning_starts: int
    eval_freq: int
    eval_episodes: int


@dataclass(frozen=True)
class Checkpoint:
    """
    One evaluated snapshot of the online run.

    :param step: Online env steps collected (and transitions stored) when it was taken
    :param eval_return: Mean return of the deterministic evaluation episodes
    :param eval_return_std: Their standard deviation
    :param model_file: SB3 zip of the model, relative to the work dir
    """

    step: int
    eval_return: float
    eval_return_std: float
    model_file: str


class OnlineRun:
    """
    An online SB3 SAC run kept in ``work_dir``: its JSON log, one SB3 zip per evaluation and every transition.

    Files are replaced atomically in the order transitions, model, log, so the log only ever names
    checkpoints whose model and transitions are complete; the transitions file may run ahead of the log.

    :param work_dir: Folder of the run (created if missing)
    :param config: Settings of the run; must match those of a run already in ``work_dir``
    :param verbose: 1 prints one line per evaluation
    """

    def __init__(self, work_dir: str | Path, config: OnlineRunConfig, verbose: int = 0) -> None:
        self.work_dir = Path(work_dir)
        self.config = config
        self.verbose = verbose
        self.checkpoints = self._read_log()

    @property
    def steps_done(self) -> int:
        """:return: Online steps of the last checkpoint (0 before the first one)"""
        return self.checkpoints[-1].step if self.checkpoints else 0

    def train(self, online_steps: int) -> None:
        """
        Train until ``online_steps`` steps, continuing from the last checkpoint and its transitions.

        :param online_steps: Total online env steps of the run
        """
        if self.steps_done >= online_steps:
            return
        (self.work_dir / CHECKPOINT_DIR).mkdir(parents=True, exist_ok=True)
        env = Monitor(make_env(self.config.env_id))
        # Room for every transition: with online_steps <= SAC's default buffer_size (1e6) nothing is ever evicted
        # in either case, so training is the same as with the default.
        model = self._resume(env, online_steps) if self.checkpoints else self._new_model(env, online_steps)
        eval_env = DummyVecEnv([lambda: Monitor(make_env(self.config.env_id))])
        try:
            model.learn(
                online_steps - model.num_timesteps,
                callback=_CheckpointCallback(self, eval_env),
                reset_num_timesteps=not self.checkpoints,
            )
        finally:
            eval_env.close()
            env.close()

    def load_model(self, checkpoint: Checkpoint) -> SAC:
        """
        :param checkpoint: One of :attr:`checkpoints`
        :return: Its SAC model (without env or replay data)
        """
        return SAC.load(self.work_dir / checkpoint.model_file, device="cpu")

    def transitions(self, n_steps: int) -> dict[str, np.ndarray]:
        """
        The first ``n_steps`` online transitions, in collection order, with actions in the env's own bounds.

        :param n_steps: Number of transitions (at most :attr:`steps_done`)
        :return: Arrays ``observations, next_observations, actions, rewards, terminations, truncations``
        """
        with np.load(self.work_dir / TRANSITIONS_FILE) as stored:
            arrays = {name: stored[name][:n_steps] for name in stored.files}
        if len(arrays["rewards"]) < n_steps:
            raise ValueError(f"{self.work_dir / TRANSITIONS_FILE} holds {len(arrays['rewards'])} transitions, not {n_steps}")
        low, high = self._action_bounds()
        dones, timeouts = arrays["dones"].astype(bool), arrays["timeouts"].astype(bool)
        return {
            "observations": arrays["observations"],
            "next_observations": arrays["next_observations"],
            # The inverse of SAC's scale_action, in float32 as SB3 computed the action the env received.
            "actions": low + (0.5 * (arrays["buffer_actions"] + 1.0) * (high - low)),
            "rewards": arrays["rewards"],
            "terminations": dones & ~timeouts,
            "truncations": dones & timeouts,
        }

    def save_checkpoint(self, model: SAC, eval_return: float, eval_return_std: float) -> None:
        """
        Write the transitions, the model and the log entry of a new checkpoint at ``model.num_timesteps``.

        :param model: The model being trained, with its replay buffer
        :param eval_return: Mean evaluation return
        :param eval_return_std: Its standard deviation
        """
        step = model.num_timesteps
        _write_buffer(model.replay_buffer, self.work_dir / TRANSITIONS_FILE)  # type: ignore[arg-type]
        model_file = f"{CHECKPOINT_DIR}/step_{step:08d}.zip"
        with atomic_path(self.work_dir / model_file) as partial:
            model.save(partial)
        self.checkpoints.append(Checkpoint(step, eval_return, eval_return_std, model_file))
        self._write_log()
        if self.verbose:
            print(f"online SAC on {self.config.env_id}: step {step}, eval return {eval_return:.1f} +- {eval_return_std:.1f}")

    def _new_model(self, env: Monitor, online_steps: int) -> SAC:
        return SAC(
            "MlpPolicy",
            env,
            buffer_size=online_steps,
            learning_starts=self.config.learning_starts,
            seed=self.config.seed,
            device="cpu",
        )

    def _resume(self, env: Monitor, online_steps: int) -> SAC:
        last = self.checkpoints[-1]
        model = SAC.load(self.work_dir / last.model_file, env=env, device="cpu", buffer_size=online_steps)
        model.set_random_seed(int(seeded_rng(self.config.seed, f"resume-{last.step}").integers(2**31)))
        _restore_buffer(model.replay_buffer, self.work_dir / TRANSITIONS_FILE, last.step)  # type: ignore[arg-type]
        return model

    def _action_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        env = make_env(self.config.env_id)
        assert isinstance(env.action_space, spaces.Box)
        low, high = env.action_space.low, env.action_space.high
        env.close()
        return low, high

    def _read_log(self) -> list[Checkpoint]:
        path = self.work_dir / LOG_FILE
        if not path.exists():
            return []
        try:
            log = json.loads(path.read_text())
            stored_config = OnlineRunConfig(**log["config"])
            checkpoints = [Checkpoint(**entry) for entry in log["checkpoints"]]
        except (ValueError, KeyError, TypeError) as error:
            raise ValueError(f"{path} is not an online-run log of this builder: {error}") from error
        if stored_config != self.config:
            changed = {
                name: (value, getattr(self.config, name))
                for name, value in dataclasses.asdict(stored_config).items()
                if value != getattr(self.config, name)
            }
            raise ValueError(
                f"{path} belongs to a run with other settings (stored, requested): {changed}; use another work dir"
            )
        return checkpoints

    def _write_log(self) -> None:
        log = {"config": dataclasses.asdict(self.config), "checkpoints": [dataclasses.asdict(c) for c in self.checkpoints]}
        write_text(self.work_dir / LOG_FILE, json.dumps(log, indent=2))


class _CheckpointCallback(BaseCallback):
    """
    Evaluate and checkpoint every ``eval_freq`` steps and at the end of training.

    Checkpoints are taken at the start of a rollout: the transitions of the last step are stored
    and the gradient steps that follow it are done, so a resumed run picks up exactly there.
    """

    def __init__(self, run: OnlineRun, eval_env: VecEnv) -> None:
        super().__init__()
        self.run = run
        self.eval_env = eval_env

    def _on_step(self) -> bool:
        return True

    def _on_rollout_start(self) -> None:
        if self.num_timesteps % self.run.config.eval_freq == 0:
            self._checkpoint()

    def _on_training_end(self) -> None:
        self._checkpoint()

    def _checkpoint(self) -> None:
        if self.num_timesteps in (0, self.run.steps_done):
            return
        # The same start states at every evaluation, so checkpoints are compared on equal terms.
        self.eval_env.seed(int(seeded_rng(self.run.config.seed, "evaluation").integers(2**31)))
        mean, std = evaluate_policy(self.model, self.eval_env, n_eval_episodes=self.run.config.eval_episodes)
        self.run.save_checkpoint(self.model, float(mean), float(std))  # type: ignore[arg-type]


def _write_buffer(buffer: ReplayBuffer, path: Path) -> None:
    """Save the filled part of a single-env replay buffer as a compressed .npz (no pickle)."""
    n_stored = buffer.size()
    with atomic_path(path) as partial, open(partial, "wb") as file:
        np.savez_compressed(
            file,
            observations=buffer.observations[:n_stored, 0],
            next_observations=buffer.next_observations[:n_stored, 0],
            buffer_actions=buffer.actions[:n_stored, 0],
            rewards=buffer.rewards[:n_stored, 0],
            dones=buffer.dones[:n_stored, 0],
            timeouts=buffer.timeouts[:n_stored, 0],
        )


def _restore_buffer(buffer: ReplayBuffer, path: Path, n_steps: int) -> None:
    """
    Refill a replay buffer with the first ``n_steps`` stored transitions.

    The episode running at the checkpoint is cut there (a fresh one starts on resume), so its last
    transition is marked done by timeout: SB3 keeps bootstrapping from it, as it did before the cut.
    """
    with np.load(path) as stored:
        for name in ("observations", "next_observations", "rewards", "dones", "timeouts"):
            getattr(buffer, name)[:n_steps, 0] = stored[name][:n_steps]
        buffer.actions[:n_steps, 0] = stored["buffer_actions"][:n_steps]
    if not buffer.dones[n_steps - 1, 0]:
        buffer.dones[n_steps - 1, 0] = buffer.timeouts[n_steps - 1, 0] = 1.0
    buffer.pos = n_steps % buffer.buffer_size
    buffer.full = n_steps == buffer.buffer_size
