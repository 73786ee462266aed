"""
The OOD set D_ood of the paper's appendix A.3: pairs of a random policy that an autoencoder trained on the
dataset reconstructs with a much larger Monte Carlo dropout variance than any dataset pair.

Independent of the RLAD detectors: its own autoencoder, its own threshold (``threshold_factor`` times the
largest variance over the dataset's pairs; the paper's factor is 10).
"""

import itertools
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch as th
from torch import nn

from sb3_rlad.analysis.qvalues import StateActionSet, scale_actions
from sb3_rlad.common.files import atomic_path
from sb3_rlad.common.offline_buffer import OfflineReplayBuffer
from sb3_rlad.datasets.writing import collect_random_episodes, seeded_rng
from sb3_rlad.detectors.base import BaseDetector, TrainingConfig


class MCDropoutAutoencoder(BaseDetector):
    """
    An autoencoder with dropout after every hidden layer; the score of a pair is the variance of its
    reconstruction error (mean squared error over the standardized features) across ``mc_samples``
    forward passes with dropout on (Gal and Ghahramani 2016). Higher is more anomalous.

    :param hidden_sizes: Hidden layer widths of the encoder (the decoder mirrors them)
    :param latent_dim: Width of the code; None: half the input dimension (at least 2)
    :param dropout: Dropout probability of every hidden layer
    :param mc_samples: Stochastic forward passes per scored pair
    :param validation_fraction: Fraction of the data held out for early stopping
    :param patience: Epochs without a validation improvement before training stops
    :param weight_decay: L2 penalty of the optimizer
    """

    default_batch_size = 256

    def __init__(
        self,
        hidden_sizes: Sequence[int] = (64, 64),
        latent_dim: int | None = None,
        dropout: float = 0.1,
        mc_samples: int = 50,
        validation_fraction: float = 0.1,
        patience: int = 5,
        weight_decay: float = 0.0,
    ) -> None:
        super().__init__(validation_fraction=validation_fraction, patience=patience, weight_decay=weight_decay)
        if not 0.0 < dropout < 1.0:
            raise ValueError(f"dropout must be in (0, 1): MC dropout needs dropout, got {dropout}")
        if mc_samples < 2:
            raise ValueError(f"mc_samples must be at least 2 to have a variance, got {mc_samples}")
        self.hidden_sizes = tuple(hidden_sizes)
        self.latent_dim = latent_dim
        self.dropout = dropout
        self.mc_samples = mc_samples
        self.network = nn.Sequential()

    def _build(self, input_dim: int) -> None:
        latent_dim = self.latent_dim or max(2, input_dim // 2)
        widths = [input_dim, *self.hidden_sizes, latent_dim, *reversed(self.hidden_sizes)]
        layers: list[nn.Module] = []
        for n_in, n_out in itertools.pairwise(widths):
            layers += [nn.Linear(n_in, n_out), nn.ReLU(), nn.Dropout(self.dropout)]
        self.network = nn.Sequential(*layers, nn.Linear(widths[-1], input_dim))

    def _reconstruction_error(self, standardized: th.Tensor) -> th.Tensor:
        return ((self.network(standardized) - standardized) ** 2).mean(dim=1)

    def _train_standardized(self, train: th.Tensor, validation: th.Tensor, config: TrainingConfig) -> dict[str, Any]:
        def loss(batch: th.Tensor) -> th.Tensor:
            return self._reconstruction_error(batch).mean()

        history = self._run_phase(loss, list(self.network.parameters()), train, validation, config, "autoencoder")
        return {"reconstruction_loss": history}

    def _score(self, inputs: th.Tensor) -> th.Tensor:
        standardized = (inputs - self.input_mean) / self.input_std
        self.network.train()  # dropout on: each pass draws new masks
        try:
            errors = th.stack([self._reconstruction_error(standardized) for _ in range(self.mc_samples)])
        finally:
            self.network.eval()
        return errors.var(dim=0)


@dataclass(frozen=True)
class OODResult:
    """
    The outcome of an extraction.

    :param ood: The pairs above the threshold, D_ood
    :param variances: Their MC dropout variances
    :param threshold: ``threshold_factor`` x ``max_train_variance``
    :param max_train_variance: The largest variance over the dataset's pairs that set the threshold
    :param n_candidates: Random-policy pairs tested
    """

    ood: StateActionSet
    variances: np.ndarray
    threshold: float
    max_train_variance: float
    n_candidates: int

    def save(self, path: str | Path) -> None:
        """
        Write an ``.npz`` (plain arrays, no pickle) that :meth:`load` reads, atomically.

        :param path: The file (``.npz`` is appended to a name without it, as ``np.savez`` does)
        """
        path = Path(path)
        with atomic_path(path if path.name.endswith(".npz") else Path(f"{path}.npz")) as partial:
            np.savez(
                partial,
                observations=self.ood.observations,
                actions=self.ood.actions,
                variances=self.variances,
                threshold=self.threshold,
                max_train_variance=self.max_train_variance,
                n_candidates=self.n_candidates,
            )

    @classmethod
    def load(cls, path: str | Path, name: str = "D_ood") -> "OODResult":
        """
        :param path: A file written by :meth:`save`
        :param name: Name of the set
        :return: The result
        """
        with np.load(path, allow_pickle=False) as stored:
            missing = {"observations", "actions", "variances", "threshold"} - set(stored.files)
            if missing:
                raise ValueError(f"{path} is not an OOD set file of this toolkit: it lacks {sorted(missing)}")
            return cls(
                ood=StateActionSet(name, stored["observations"], stored["actions"]),
                variances=stored["variances"],
                threshold=float(stored["threshold"]),
                max_train_variance=float(stored["max_train_variance"]),
                n_candidates=int(stored["n_candidates"]),
            )


class OODExtractor:
    """
    Fit the MC dropout autoencoder on a dataset's (s, a) pairs and flag the pairs whose variance exceeds
    ``threshold_factor`` times the largest variance over those pairs.

    Pairs go in with actions rescaled to [-1, 1] (as the dataset buffer stores them), so that every
    action dimension has the same scale whatever the bounds.

    :param threshold_factor: Multiple of the largest training variance above which a pair is OOD (paper: 10)
    :param threshold_samples: Training pairs the largest variance is taken over (None: all)
    :param autoencoder: The autoencoder to fit (default: :class:`MCDropoutAutoencoder` with its defaults)
    :param fit_kwargs: ``fit()`` arguments of the autoencoder (epochs, batch_size, lr, device)
    :param seed: Seed of the fit, the subsample and the dropout masks
    """

    def __init__(
        self,
        threshold_factor: float = 10.0,
        threshold_samples: int | None = None,
        autoencoder: MCDropoutAutoencoder | None = None,
        fit_kwargs: dict[str, Any] | None = None,
        seed: int = 0,
    ) -> None:
        if threshold_factor <= 0:
            raise ValueError(f"threshold_factor must be positive, got {threshold_factor}")
        if threshold_samples is not None and threshold_samples < 1:
            raise ValueError(f"threshold_samples must be at least 1, got {threshold_samples}")
        self.threshold_factor = threshold_factor
        self.threshold_samples = threshold_samples
        self.autoencoder = autoencoder or MCDropoutAutoencoder()
        self.fit_kwargs = fit_kwargs or {}
        self.seed = seed
        self.max_train_variance: float | None = None

    @property
    def threshold(self) -> float:
        """:return: The variance above which a pair is OOD"""
        if self.max_train_variance is None:
            raise RuntimeError("The OODExtractor is not fitted: call fit() first")
        return self.threshold_factor * self.max_train_variance

    def fit(self, observations: np.ndarray, scaled_actions: np.ndarray) -> "OODExtractor":
        """
        :param observations: The dataset's observations, shape (n, obs_dim)
        :param scaled_actions: Its actions rescaled to [-1, 1], shape (n, action_dim)
        :return: This extractor
        """
        self.autoencoder.fit((observations, scaled_actions), seed=self.seed, **self.fit_kwargs)
        rows = np.arange(len(observations))
        if self.threshold_samples is not None and self.threshold_samples < len(rows):
            rows = seeded_rng(self.seed, "ood-threshold").choice(len(rows), self.threshold_samples, replace=False)
        self.max_train_variance = float(self.variances(observations[rows], scaled_actions[rows]).max())
        return self

    def variances(self, observations: np.ndarray, scaled_actions: np.ndarray) -> np.ndarray:
        """
        :param observations: Shape (n, obs_dim)
        :param scaled_actions: Actions rescaled to [-1, 1], shape (n, action_dim)
        :return: The MC dropout variance of each pair's reconstruction error, shape (n,) (the same masks for
            the same seed and inputs)
        """
        device = self.autoencoder.device
        with th.random.fork_rng(devices=[device] if device.type == "cuda" else []):
            th.manual_seed(self.seed)
            return self.autoencoder.score(observations, scaled_actions).cpu().numpy().astype(np.float64)

    def is_ood(self, observations: np.ndarray, scaled_actions: np.ndarray) -> np.ndarray:
        """
        :param observations: Shape (n, obs_dim)
        :param scaled_actions: Actions rescaled to [-1, 1], shape (n, action_dim)
        :return: Boolean mask, True where the variance exceeds :attr:`threshold`
        """
        return self.variances(observations, scaled_actions) > self.threshold


def random_policy_pairs(buffer: OfflineReplayBuffer, n_steps: int, seed: int = 0, name: str = "random") -> StateActionSet:
    """
    :param buffer: The dataset, whose env is stepped
    :param n_steps: Minimum number of steps of the uniform-random policy (rounded up to whole episodes)
    :param seed: Seed of the resets and the actions
    :param name: Name of the set
    :return: The (s, a) pairs it visited: observations as the buffer holds them, actions in the env's own units
    """
    if n_steps < 1:
        raise ValueError(f"n_steps must be at least 1, got {n_steps}")
    env = buffer.make_env()
    try:
        episodes = collect_random_episodes(env, n_steps, seed)
    finally:
        env.close()
    observations = buffer.transforms.normalize_obs(np.concatenate([episode.observations[:-1] for episode in episodes]))
    observations = observations.astype(np.float32)
    actions = np.concatenate([episode.actions for episode in episodes]).astype(np.float32)
    return StateActionSet(name, observations, actions)


def extract_ood(
    buffer: OfflineReplayBuffer,
    n_random_steps: int = 10_000,
    extractor: OODExtractor | None = None,
    seed: int = 0,
    name: str = "D_ood",
) -> OODResult:
    """
    The paper's D_ood: fit ``extractor`` on the dataset's pairs, run a uniform-random policy in the dataset's env
    and keep the pairs it flags.

    :param buffer: The dataset, loaded without observation transforms
    :param n_random_steps: Random-policy steps (rounded up to whole episodes)
    :param extractor: The extractor to fit (default: :class:`OODExtractor` with the paper's factor 10)
    :param seed: Seed of the random policy (the extractor has its own)
    :param name: Name of the set
    :return: The OOD set and the threshold that made it
    """
    if buffer.transforms.obs_mean is not None:
        raise ValueError(f"Dataset {buffer.dataset_name} was loaded with normalize_observations: load it without transforms")
    candidates = random_policy_pairs(buffer, n_random_steps, seed)
    extractor = extractor or OODExtractor(seed=seed)
    extractor.fit(buffer.observations.cpu().numpy(), buffer.actions.cpu().numpy())
    variances = extractor.variances(candidates.observations, scale_actions(candidates.actions, buffer.action_space))
    mask = variances > extractor.threshold
    assert extractor.max_train_variance is not None
    return OODResult(
        ood=StateActionSet(name, candidates.observations[mask], candidates.actions[mask]),
        variances=variances[mask],
        threshold=extractor.threshold,
        max_train_variance=extractor.max_train_variance,
        n_candidates=len(candidates),
    )
