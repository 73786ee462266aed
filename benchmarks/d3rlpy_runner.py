"""
Train one d3rlpy algorithm on a dataset exported by ``benchmarks/peers.py`` and export its greedy policy.

Runs INSIDE the d3rlpy virtual environment that ``peers.py`` creates (d3rlpy 2.8.1 pins gymnasium 1.0.0,
so it never shares the project's environment); it imports d3rlpy, numpy and torch only::

    benchmarks/.venv-d3rlpy/bin/python benchmarks/d3rlpy_runner.py SPEC.json

``SPEC.json`` (written by ``peers.py``): ``dataset`` (the ``.npz``: ``observations, actions, rewards,
terminals, timeouts`` in d3rlpy's ``MDPDataset`` layout, plus ``n_transitions``), ``config`` (a d3rlpy
config class, ``"TD3PlusBCConfig"``), ``kwargs`` (its arguments; a ``*encoder_factory`` is given as a list
of hidden units or as ``{"hidden_units": [...], "use_layer_norm": true}``, an ``*optim_factory`` as
``{"cosine_t_max": n}``), ``steps``, ``seed``, ``threads``, ``output`` (a folder) and optionally ``warmup_steps``
(trained first, untimed). The runner builds the ``MDPDataset``, checks that it holds exactly ``n_transitions``
transitions, builds the networks, then times ``fit(n_steps=steps)`` alone (one epoch, no logging, no
evaluation) and writes ``policy.pt`` (``save_policy``: TorchScript of the greedy policy) and ``result.json``
(``steps_per_s``, ``seconds``, ``transition_count``, ``d3rlpy_version``) in ``output``.
"""

import json
import os
import sys
import time
from pathlib import Path
from typing import Any

import d3rlpy
import numpy as np
import torch as th


def make_argument(key: str, value: Any) -> Any:
    """
    :return: A config argument: an ``*encoder_factory`` given as hidden units (or as ``{"hidden_units": [...],
        "use_layer_norm": bool}``) is a ReLU MLP, an ``*optim_factory`` given as ``{"cosine_t_max": n}`` is Adam with
        a cosine decay to 0 over n steps; anything else as it is
    """
    if key.endswith("encoder_factory"):
        encoder = value if isinstance(value, dict) else {"hidden_units": value}
        return d3rlpy.models.VectorEncoderFactory(**encoder)
    if key.endswith("optim_factory"):
        schedule = d3rlpy.optimizers.CosineAnnealingLRFactory(T_max=value["cosine_t_max"])
        return d3rlpy.optimizers.AdamFactory(lr_scheduler_factory=schedule)
    return value


def make_config(name: str, kwargs: dict[str, Any]) -> Any:
    """
    :param name: A config class of ``d3rlpy.algos``
    :param kwargs: Its arguments, see :func:`make_argument`
    :return: The config
    """
    return getattr(d3rlpy.algos, name)(**{key: make_argument(key, value) for key, value in kwargs.items()})


def load_dataset(path: Path) -> d3rlpy.dataset.MDPDataset:
    """
    :param path: The exported ``.npz``
    :return: The dataset, checked to hold every exported transition
    """
    with np.load(path) as data:
        dataset = d3rlpy.dataset.MDPDataset(
            observations=data["observations"],
            actions=data["actions"],
            rewards=data["rewards"],
            terminals=data["terminals"],
            timeouts=data["timeouts"],
            action_space=d3rlpy.constants.ActionSpace.CONTINUOUS,
        )
        expected = int(data["n_transitions"])
    if dataset.transition_count != expected:
        raise ValueError(f"{path}: d3rlpy sees {dataset.transition_count} transitions, the export holds {expected}")
    return dataset


def fit(algo: Any, dataset: d3rlpy.dataset.MDPDataset, steps: int) -> None:
    """Train ``algo`` for ``steps`` gradient steps in one epoch, without logging or evaluation"""
    algo.fit(
        dataset,
        n_steps=steps,
        n_steps_per_epoch=steps,
        logger_adapter=d3rlpy.logging.NoopAdapterFactory(),
        show_progress=False,
    )


def main(spec_path: str) -> None:
    spec = json.loads(Path(spec_path).read_text())
    th.set_num_threads(spec["threads"])
    d3rlpy.seed(spec["seed"])
    dataset = load_dataset(Path(spec["dataset"]))
    algo = make_config(spec["config"], spec["kwargs"]).create(device=False)
    algo.build_with_dataset(dataset)
    if spec.get("warmup_steps", 0):
        fit(algo, dataset, spec["warmup_steps"])
    steps = spec["steps"]
    start = time.perf_counter()
    fit(algo, dataset, steps)
    seconds = time.perf_counter() - start
    output = Path(spec["output"])
    algo.save_policy(str(output / "policy.pt"))
    result = {
        "steps_per_s": steps / seconds,
        "seconds": seconds,
        "transition_count": dataset.transition_count,
        "d3rlpy_version": d3rlpy.__version__,
    }
    tmp = output / "result.json.tmp"
    tmp.write_text(json.dumps(result))
    os.replace(tmp, output / "result.json")


if __name__ == "__main__":
    main(sys.argv[1])
