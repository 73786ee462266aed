"""The detectors' training loop: Adam over shuffled mini-batches with early stopping, seeding and progress bars."""

import math
import warnings
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any, NamedTuple

import torch as th
from torch import nn

try:
    from tqdm import TqdmExperimentalWarning

    warnings.filterwarnings("ignore", category=TqdmExperimentalWarning)
    from tqdm.rich import tqdm
except ImportError:
    tqdm = None

LossFunction = Callable[[th.Tensor], th.Tensor]

# Samples per chunk when a whole data set goes through a network without gradients
CHUNK_SIZE = 65_536


class TrainingConfig(NamedTuple):
    """Optimization settings of one ``fit()`` call, shared by its training phases."""

    epochs: int | None
    batch_size: int
    lr: float
    progress_bar: bool


def run_phase(
    module: nn.Module,
    loss_fn: LossFunction,
    parameters: list[nn.Parameter],
    train: th.Tensor,
    validation: th.Tensor,
    config: TrainingConfig,
    description: str,
    patience: int,
    weight_decay: float,
    on_epoch_end: Callable[[], None] | None = None,
) -> list[float]:
    """
    Adam on ``loss_fn`` over shuffled mini-batches (the last incomplete one dropped), with early stopping
    on the validation loss; the state of ``module`` at the best validation epoch is restored.

    :param module: The module that holds ``parameters`` (switched to training mode for each epoch)
    :param loss_fn: Mean loss of a batch of standardized inputs
    :param parameters: Parameters to optimize
    :param train: Standardized training inputs
    :param validation: Standardized validation inputs (empty: no early stopping)
    :param config: Epochs (not None), batch size, learning rate, progress bar
    :param description: Name of the phase for the progress bar
    :param patience: Epochs without a validation improvement before the phase stops
    :param weight_decay: L2 penalty of the optimizer
    :param on_epoch_end: Called after each epoch, before validation
    :return: Validation loss (or last training loss without validation data) per epoch
    """
    assert config.epochs is not None
    batch_size = config.batch_size
    optimizer = th.optim.Adam(parameters, lr=config.lr, weight_decay=weight_decay)
    steps_per_epoch = max(1, len(train) // batch_size)
    early_stopping = _EarlyStopping(module, patience) if len(validation) > 0 else None
    history: list[float] = []
    with _progress(config.progress_bar, config.epochs * steps_per_epoch, description) as pbar:
        for epoch in range(config.epochs):
            module.train()
            order = th.randperm(len(train), device=train.device)[: steps_per_epoch * batch_size]
            for indices in order.split(batch_size):
                loss = loss_fn(train[indices])
                optimizer.zero_grad(set_to_none=True)
                loss.backward()
                optimizer.step()
                if pbar is not None:
                    pbar.update(1)
            if on_epoch_end is not None:
                on_epoch_end()
            if pbar is not None:
                pbar.set_postfix(epoch=f"{epoch + 1}/{config.epochs}", loss=f"{loss.item():.4g}")
            if early_stopping is None:
                history.append(loss.item())
                continue
            history.append(mean_loss(module, loss_fn, validation))
            if pbar is not None:
                pbar.set_postfix(epoch=f"{epoch + 1}/{config.epochs}", loss=f"{loss.item():.4g}",
                                 validation_loss=f"{history[-1]:.4g}")  # fmt: skip
            if early_stopping.should_stop(history[-1]):
                break
    if early_stopping is not None:
        early_stopping.restore_best()
    return history


@th.no_grad()
def mean_loss(module: nn.Module, loss_fn: LossFunction, inputs: th.Tensor) -> float:
    """
    :param module: The module ``loss_fn`` evaluates (switched to evaluation mode)
    :param loss_fn: Mean loss of a batch
    :param inputs: The samples
    :return: The mean of ``loss_fn`` over the samples, computed in chunks
    """
    module.eval()
    total = sum(loss_fn(chunk) * len(chunk) for chunk in inputs.split(CHUNK_SIZE))
    return float(total) / len(inputs)


class _EarlyStopping:
    """Keep the state of the best validation loss; stop after ``patience`` epochs without improvement."""

    def __init__(self, module: nn.Module, patience: int, min_relative_delta: float = 1e-4) -> None:
        self.module = module
        self.patience = patience
        self.min_relative_delta = min_relative_delta
        self.best_loss = math.inf
        self.best_state: dict[str, th.Tensor] | None = None
        self.bad_epochs = 0

    def should_stop(self, loss: float) -> bool:
        if self.best_state is None or loss < self.best_loss - self.min_relative_delta * abs(self.best_loss):
            self.best_loss = loss
            self.best_state = {key: value.clone() for key, value in self.module.state_dict().items()}
            self.bad_epochs = 0
            return False
        self.bad_epochs += 1
        return self.bad_epochs >= self.patience

    def restore_best(self) -> None:
        if self.best_state is not None:
            self.module.load_state_dict(self.best_state)


@contextmanager
def seeded(seed: int | None, device: th.device) -> Iterator[None]:
    """Seed torch inside the block without changing the caller's random state; no-op without a seed."""
    if seed is None:
        yield
        return
    with th.random.fork_rng(devices=[device] if device.type == "cuda" else []):
        th.manual_seed(seed)
        yield


def check_progress_bar(enabled: bool) -> None:
    """
    :param enabled: Whether a progress bar is asked for
    :raises ImportError: When it is but tqdm or rich is missing
    """
    if enabled and tqdm is None:
        raise ImportError("The progress bar needs tqdm and rich: pip install tqdm rich")


@contextmanager
def _progress(enabled: bool, total: int, description: str) -> Iterator[Any]:
    """A tqdm progress bar of ``total`` steps, or None when not ``enabled``."""
    if not enabled:
        yield None
        return
    pbar = tqdm(total=total, desc=description)
    try:
        yield pbar
    finally:
        pbar.close()
