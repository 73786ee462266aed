"""
The tutorials in notebooks/: every one runs top to bottom with a tiny budget, and the committed files are stripped.

Conventions the runner relies on (each notebook in notebooks/ is picked up by itself):

- the first cell is the title (markdown) and the second a code cell tagged ``parameters`` (papermill's convention)
  that assigns the budget; the runner inserts a cell after it that overrides the names of ``TINY_BUDGET`` that
  the parameters cell assigns;
- the notebook draws at least one inline plot;
- optionally, its last code cell prints a one-line JSON object, its summary, which ``SUMMARY_CHECKS`` reads.
"""

import ast
import json
import math
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import nbformat
import pytest
from nbclient import NotebookClient

REPO_ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = sorted((REPO_ROOT / "notebooks").glob("*.ipynb"))
# The budget of a notebook run in the test suite, for the parameters a notebook has
TINY_BUDGET: dict[str, int] = {
    "GRADIENT_STEPS": 20,
    "DETECTOR_EPOCHS": 1,
    "EVAL_EPISODES": 1,
    # 03_q_values
    "QSTAR_STEPS": 300,
    "OOD_RANDOM_STEPS": 500,
    "OOD_MC_SAMPLES": 5,
    "N_PAIRS": 500,
    "TSNE_PAIRS": 60,
    # 05_finetuning
    "FINETUNE_STEPS": 400,  # two Pendulum episodes: one logger dump in each finetune() call
}
CELL_TIMEOUT = 180


def parameters_cell(notebook: nbformat.NotebookNode) -> nbformat.NotebookNode:
    """:return: The second cell, which must be the code cell tagged ``parameters``"""
    cell = notebook.cells[1]
    assert cell.cell_type == "code" and "parameters" in cell.metadata.get("tags", []), "cell 2 is not tagged 'parameters'"
    return cell


def assigned_names(source: str) -> set[str]:
    """:return: The names that top-level assignments of ``source`` bind"""
    return {
        target.id
        for node in ast.parse(source).body
        if isinstance(node, ast.Assign | ast.AnnAssign)
        for target in (node.targets if isinstance(node, ast.Assign) else [node.target])
        if isinstance(target, ast.Name)
    }


def with_tiny_budget(notebook: nbformat.NotebookNode) -> nbformat.NotebookNode:
    """:return: The notebook with an ``injected-parameters`` cell after its parameters cell"""
    names = assigned_names(parameters_cell(notebook).source)
    source = "\n".join(f"{name} = {value!r}" for name, value in TINY_BUDGET.items() if name in names)
    injected = nbformat.v4.new_code_cell(source, metadata={"tags": ["injected-parameters"]})
    notebook.cells.insert(2, injected)
    return notebook


def run_notebook(path: Path, work_dir: Path) -> nbformat.NotebookNode:
    """Execute a notebook in ``work_dir``; a cell error raises nbclient's ``CellExecutionError``."""
    notebook = with_tiny_budget(nbformat.read(path, as_version=4))
    client = NotebookClient(
        notebook, timeout=CELL_TIMEOUT, kernel_name="python3", resources={"metadata": {"path": str(work_dir)}}
    )
    client.execute()
    return notebook


def summary(notebook: nbformat.NotebookNode) -> dict[str, Any] | None:
    """:return: The JSON object the last code cell printed on its last line, or None if it printed none"""
    last_code_cell = [cell for cell in notebook.cells if cell.cell_type == "code"][-1]
    text = "".join(output.get("text", "") for output in last_code_cell.outputs if output.output_type == "stream")
    lines = text.strip().splitlines()
    if not lines or not lines[-1].startswith("{"):
        return None
    return json.loads(lines[-1])


def check_quickstart(result: dict[str, Any]) -> None:
    steps = TINY_BUDGET["GRADIENT_STEPS"]
    assert result["num_timesteps"] == steps
    # OfflineEvalCallback evaluated every GRADIENT_STEPS // 5 gradient steps
    assert result["evaluated_at"] == [steps // 5 * k for k in range(1, 6)]
    assert math.isfinite(result["normalized_score"])
    # Logged every gradient step: the critic, the fixed entropy coefficient and the actor penalty of the recommended setting
    for name in ("mean_q", "penalty_actor_z", "ent_coef"):
        assert len(result[name]) == steps and all(map(math.isfinite, result[name])), name
    assert all(value == pytest.approx(0.05) for value in result["ent_coef"])
    assert result["penalty_actor_z"] != [0.0] * steps
    assert math.isfinite(result["data_score_median"]) and math.isfinite(result["random_score_median"])
    assert result["max_action_difference"] == 0.0


def check_detectors(result: dict[str, Any]) -> None:
    for detector, aurocs in result["auroc"].items():
        assert set(aurocs) == {"random", "noisy", "other"}
        assert all(0.0 <= auroc <= 1.0 for auroc in aurocs.values())
        # The full-force policy's pairs are far from random-policy data: 0.87 (Deep SVDD) and 0.78 (DAGMM) after
        # one epoch, where a detector that fails to learn scores 0.5
        assert aurocs["other"] > 0.65, detector
    weights = {(row["detector"], row["weighting"]): row for row in result["weights"]}
    for detector in result["auroc"]:
        default = weights[detector, "calibrated, w_max=1 (default)"]
        assert default["held-out max"] <= 1.0
        assert default["other mean"] < default["held-out mean"]
        assert weights[detector, "calibrated, w_max=2"]["held-out max"] <= 2.0
        assert weights[detector, "calibrated, no cap"]["held-out max"] > 1.0


def check_extending(result: dict[str, Any]) -> None:
    # The detector registered in the notebook, fitted by name, saved and loaded back as its own class
    assert result["loaded_detector"] == "Autoencoder"
    assert result["score_difference"] == 0.0
    assert 0.0 < result["bootstrap_weight"] < 1.0
    algorithms = {"RLADSAC", "RLADTD3", "RLADTQC"}
    assert result["num_timesteps"] == dict.fromkeys(algorithms, TINY_BUDGET["GRADIENT_STEPS"])
    assert result["shares_detector"] == dict.fromkeys(algorithms, True)
    assert all(math.isfinite(score) for score in result["normalized_score"].values())


def check_q_values(result: dict[str, Any]) -> None:
    models = ["offline SAC", "RLADSAC Deep SVDD", "CQL"]
    assert result["num_timesteps"] == dict.fromkeys(models, TINY_BUDGET["GRADIENT_STEPS"])
    assert len(result["grid_points"]) == 1, "every model, Q* included, on the same grids"
    assert 0 <= result["n_ood"] <= result["n_candidates"] and result["n_candidates"] >= TINY_BUDGET["OOD_RANDOM_STEPS"]
    rows = {(row["model"], row["set"]): row for row in result["summary"]}
    sets = ["D", "D_ood"] if result["n_ood"] else ["D"]
    assert set(rows) == {(model, set_name) for model in models for set_name in sets}
    for model in models:
        row = rows[model, "D"]
        assert row["n"] == TINY_BUDGET["N_PAIRS"]
        assert row["mean_q_difference"] == pytest.approx(row["mean_q"] - row["mean_q_star"])
        assert row["mean_abs_q_difference"] >= abs(row["mean_q_difference"]) - 1e-9
        assert 0.0 <= row["frac_overestimated"] <= 1.0
        # Offline SAC and CQL carry RLADSAC's weights: calibrated Deep SVDD weights, capped at 1, below it on average
        assert row["mean_weight"] == pytest.approx(rows["RLADSAC Deep SVDD", "D"]["mean_weight"])
        assert 0.0 < row["mean_weight"] < 1.0
    assert result["tsne_sets"]["D"] == TINY_BUDGET["TSNE_PAIRS"]


def check_finetuning(result: dict[str, Any]) -> None:
    offline, online = TINY_BUDGET["GRADIENT_STEPS"], TINY_BUDGET["FINETUNE_STEPS"]
    # Exactly FINETUNE_STEPS environment steps in two calls around a save and a load, counted on from the offline phase
    assert result["finetune_start"] == offline
    assert result["online_timesteps"] == online and result["num_timesteps"] == offline + online
    assert result["online_size"] == online and result["same_buffer_after_load"]
    # One callback across both phases: every GRADIENT_STEPS // 5 gradient steps, then every FINETUNE_STEPS // 6 calls,
    # and at the end of each of the three calls (learn, finetune twice) when its last step was not evaluated
    online_eval_freq = online // 6
    expected = [offline // 5 * k for k in range(1, 6)]
    expected += [step for step in range(offline + 1, offline + online + 1) if step % online_eval_freq == 0]
    expected = sorted({*expected, offline, offline + online // 2, offline + online})
    assert result["evaluated_at"] == expected
    assert result["evaluated_online_at"] == [max(step - offline, 0) for step in expected]
    assert all(map(math.isfinite, result["mean_q"])) and len(result["mean_q"]) > offline
    assert result["penalty_actor_z"] != [0.0] * len(result["penalty_actor_z"])


SUMMARY_CHECKS: dict[str, Callable[[dict[str, Any]], None]] = {
    "01_quickstart": check_quickstart,
    "02_detectors": check_detectors,
    "03_q_values": check_q_values,
    "04_extending": check_extending,
    "05_finetuning": check_finetuning,
}


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[path.stem for path in NOTEBOOKS])
def test_notebook_runs(path: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # The kernel inherits the environment: this checkout's package, one thread per kernel, and conftest's
    # private MINARI_DATASETS_PATH and HF_HUB_OFFLINE (the Pendulum dataset is built there)
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(filter(None, [str(REPO_ROOT), os.environ.get("PYTHONPATH")])))
    monkeypatch.setenv("OMP_NUM_THREADS", "1")
    notebook = run_notebook(path, tmp_path)
    outputs = [output for cell in notebook.cells if cell.cell_type == "code" for output in cell.outputs]
    assert any("image/png" in output.get("data", {}) for output in outputs), "no inline plot"
    result = summary(notebook)
    if path.stem in SUMMARY_CHECKS:
        assert result is not None, "the last code cell printed no JSON summary"
        SUMMARY_CHECKS[path.stem](result)


def test_notebooks_are_stripped() -> None:
    assert NOTEBOOKS, "no notebook in notebooks/"
    for path in NOTEBOOKS:
        notebook = nbformat.read(path, as_version=4)
        nbformat.validate(notebook)
        assert notebook.cells[0].cell_type == "markdown", f"{path.name}: the first cell is not the title"
        parameters_cell(notebook)
        for index, cell in enumerate(notebook.cells):
            if cell.cell_type == "code":
                assert cell.outputs == [] and cell.execution_count is None, f"{path.name}: cell {index + 1} has outputs"
