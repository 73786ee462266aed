"""
The analysis figures: weight vs Q_difference densities (paper figures 2 and 4), t-SNE of D and D_ood
(figure 5) and Pendulum Q-functions (figure 3). Each writes a PNG and the numbers behind it as a CSV
with the same stem.
"""

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import pandas as pd
from gymnasium import spaces
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from sklearn.manifold import TSNE

from sb3_rlad.analysis.qvalues import QFunction, StateActionSet, scale_actions
from sb3_rlad.common.files import atomic_path
from sb3_rlad.datasets.writing import seeded_rng

SET_COLOURS = ("tab:blue", "tab:red", "tab:green", "tab:purple")
# Bins per axis of the 2-D densities, and the tail share of Q_difference left outside the plotted range
DENSITY_BINS = 40
TAIL_QUANTILE = 0.005
# Pendulum-v1's bounds: angular velocity and torque
PENDULUM_MAX_SPEED = 8.0
PENDULUM_MAX_TORQUE = 2.0


def _save(figure: Figure, table: pd.DataFrame, path: str | Path) -> Path:
    """
    Write ``path`` (PNG) and its numbers as the CSV next to it, each through a temporary file; return the PNG's path.
    Figures are built with matplotlib's object-oriented API, so no pyplot backend is chosen or changed.
    """
    path = Path(path).with_suffix(".png")
    with atomic_path(path) as partial:
        figure.savefig(partial, format="png", dpi=120, bbox_inches="tight")
    with atomic_path(path.with_suffix(".csv")) as partial:
        table.to_csv(partial, index=False, float_format="%.6g")
    return path


def plot_weight_q_difference(table: pd.DataFrame, path: str | Path) -> Path:
    """
    One panel per model: the density of (Q_difference, weight) of each set as contour lines, and the
    marginal of Q_difference above it; a model without weights shows the marginal only.

    :param table: Output of :func:`sb3_rlad.analysis.q_difference_table`
    :param path: The PNG to write; its rows go to the CSV of the same stem
    :return: The PNG's path
    """
    models, sets = list(dict.fromkeys(table["model"])), list(dict.fromkeys(table["set"]))
    low, high = np.quantile(table["q_difference"], [TAIL_QUANTILE, 1 - TAIL_QUANTILE])
    low, high = min(low, 0.0), max(high, 0.0)
    if high - low < 1e-6:  # all differences 0: a unit-wide range around it
        low, high = low - 0.5, high + 0.5
    x_bins = np.linspace(low, high, DENSITY_BINS + 1)
    weights = table["weight"].to_numpy()
    w_high = float(np.nanmax(weights)) if np.isfinite(weights).any() else 1.0
    y_bins = np.linspace(0.0, w_high * 1.02 + 1e-6, DENSITY_BINS + 1)
    figure = Figure(figsize=(4.5 * len(models), 5.5))
    axes = figure.subplots(2, len(models), squeeze=False, sharex=True, gridspec_kw={"height_ratios": [1, 3]})
    for column, model in enumerate(models):
        marginal, joint = axes[0, column], axes[1, column]
        for colour, set_name in zip(SET_COLOURS, sets, strict=False):
            rows = table[(table["model"] == model) & (table["set"] == set_name)]
            marginal.hist(rows["q_difference"].clip(x_bins[0], x_bins[-1]), bins=x_bins, density=True,
                          histtype="step", color=colour, label=set_name)  # fmt: skip
            if rows["weight"].notna().all():
                _density_contours(joint, rows["q_difference"].to_numpy(), rows["weight"].to_numpy(), x_bins, y_bins, colour)
        for axis in (marginal, joint):
            axis.axvline(0.0, color="black", linewidth=0.8, linestyle=":")
        marginal.set_title(model)
        joint.set_xlabel("Q_difference = Q - Q*")
        joint.set_ylabel(_weight_label(table[table["model"] == model]))
        marginal.legend(fontsize="small")
    return _save(figure, table, path)


def _density_contours(axis: Axes, x: np.ndarray, y: np.ndarray, x_bins: np.ndarray, y_bins: np.ndarray, colour: str) -> None:
    density, _, _ = np.histogram2d(x.clip(x_bins[0], x_bins[-1]), y, bins=(x_bins, y_bins), density=True)
    if density.max() <= 0:
        return
    centres_x, centres_y = (x_bins[1:] + x_bins[:-1]) / 2, (y_bins[1:] + y_bins[:-1]) / 2
    levels = density.max() * np.array([0.02, 0.1, 0.3, 0.6])
    axis.contour(centres_x, centres_y, density.T, levels=levels, colors=colour, linewidths=1.0)


def _weight_label(rows: pd.DataFrame) -> str:
    sources = [source for source in dict.fromkeys(rows["weight_source"]) if source]
    model = rows["model"].iloc[0]
    if not sources:
        return "weight (none)"
    return "weight" if sources == [model] else f"weight of {sources[0]}"


def tsne_table(
    sets: Sequence[StateActionSet],
    action_space: spaces.Box,
    n_per_set: int = 1_000,
    perplexity: float = 30.0,
    seed: int = 0,
) -> pd.DataFrame:
    """
    A 2-D t-SNE embedding of the sets' (s, a) pairs, standardized with the first set's statistics.

    :param sets: The sets (the first one, D, sets the standardization)
    :param action_space: The env's action space (actions are rescaled to [-1, 1] first)
    :param n_per_set: Pairs drawn from each set (all of a smaller set)
    :param perplexity: t-SNE perplexity (must be below the number of pairs)
    :param seed: Seed of the draw and of t-SNE
    :return: ``set, x, y`` per embedded pair
    """
    rng = seeded_rng(seed, "tsne")
    chosen = [pairs_set for pairs_set in sets if len(pairs_set) > 0]
    inputs, names = [], []
    for pairs in chosen:
        rows = rng.choice(len(pairs), min(n_per_set, len(pairs)), replace=False)
        inputs.append(np.concatenate([pairs.observations[rows], scale_actions(pairs.actions[rows], action_space)], axis=1))
        names += [pairs.name] * len(rows)
    if len(names) <= perplexity:
        raise ValueError(f"t-SNE needs more pairs than perplexity={perplexity:g}, got {len(names)}")
    mean, std = inputs[0].mean(axis=0), inputs[0].std(axis=0)
    standardized = (np.concatenate(inputs) - mean) / np.where(std > 1e-6, std, 1.0)
    embedding = TSNE(perplexity=perplexity, init="pca", random_state=seed).fit_transform(standardized)
    return pd.DataFrame({"set": names, "x": embedding[:, 0], "y": embedding[:, 1]})


def plot_tsne(table: pd.DataFrame, path: str | Path, title: str = "") -> Path:
    """
    :param table: Output of :func:`tsne_table`
    :param path: The PNG to write; its rows go to the CSV of the same stem
    :param title: Figure title (the dataset)
    :return: The PNG's path
    """
    figure = Figure(figsize=(5.5, 5))
    axis = figure.subplots()
    for colour, set_name in zip(SET_COLOURS, dict.fromkeys(table["set"]), strict=False):
        rows = table[table["set"] == set_name]
        axis.scatter(rows["x"], rows["y"], s=4, alpha=0.6, color=colour, label=f"{set_name} ({len(rows)})")
    axis.set_title(title or "t-SNE of (s, a)")
    axis.set_xticks([])
    axis.set_yticks([])
    axis.legend(markerscale=3)
    return _save(figure, table, path)


def pendulum_q_table(
    q_functions: Mapping[str, QFunction],
    n_points: int = 101,
    action: float = 0.0,
    velocity: float = 0.0,
) -> pd.DataFrame:
    """
    Pendulum-v1 Q-functions on two grids (paper section 5.2); the angle is 0 upright, +-pi hanging down.

    :param q_functions: The models by label
    :param n_points: Grid points per axis
    :param action: Torque of the angle x angular velocity grid
    :param velocity: Angular velocity of the angle x torque grid
    :return: ``grid, model, angle, value, fixed, q``: ``grid`` is ``"velocity"`` (value: the angular velocity,
        fixed: the torque ``action``) or ``"action"`` (value: the torque, fixed: the velocity ``velocity``)
    """
    if n_points < 2:
        raise ValueError(f"n_points must be at least 2, got {n_points}")
    angles = np.linspace(-np.pi, np.pi, n_points)
    grids = {
        "velocity": np.linspace(-PENDULUM_MAX_SPEED, PENDULUM_MAX_SPEED, n_points),
        "action": np.linspace(-PENDULUM_MAX_TORQUE, PENDULUM_MAX_TORQUE, n_points),
    }
    frames = []
    for grid, values in grids.items():
        angle, value = (axis.ravel() for axis in np.meshgrid(angles, values, indexing="ij"))
        speed = value if grid == "velocity" else np.full_like(angle, velocity)
        torque = np.full_like(angle, action) if grid == "velocity" else value
        observations = np.stack([np.cos(angle), np.sin(angle), speed], axis=1).astype(np.float32)
        for label, q_function in q_functions.items():
            q = q_function(observations, torque[:, None].astype(np.float32))
            fixed = action if grid == "velocity" else velocity
            frames.append(pd.DataFrame({"grid": grid, "model": label, "angle": angle, "value": value, "fixed": fixed, "q": q}))
    return pd.concat(frames, ignore_index=True)


def plot_pendulum_q(table: pd.DataFrame, path: str | Path) -> Path:
    """
    One column per model, one row per grid, one colour scale per row.

    :param table: Output of :func:`pendulum_q_table`
    :param path: The PNG to write; its rows go to the CSV of the same stem
    :return: The PNG's path
    """
    models, grids = list(dict.fromkeys(table["model"])), list(dict.fromkeys(table["grid"]))
    figure = Figure(figsize=(4 * len(models) + 1, 3.5 * len(grids)))
    axes = figure.subplots(len(grids), len(models), squeeze=False)
    for row, grid in enumerate(grids):
        rows = table[table["grid"] == grid]
        vmin, vmax = rows["q"].min(), rows["q"].max()
        for column, model in enumerate(models):
            image = rows[rows["model"] == model].pivot(index="value", columns="angle", values="q")
            axis = axes[row, column]
            mesh = axis.pcolormesh(image.columns, image.index, image.to_numpy(), vmin=vmin, vmax=vmax, shading="auto")
            axis.set_title(model if row == 0 else "")
            axis.set_xlabel("angle (rad, 0 = upright)")
            if column == 0:
                fixed = rows["fixed"].iloc[0]
                label = f"angular velocity (torque {fixed:g})" if grid == "velocity" else f"torque (velocity {fixed:g})"
                axis.set_ylabel(label)
        figure.colorbar(mesh, ax=list(axes[row]), label="Q(s, a)")
    return _save(figure, table, path)
