"""python -m sb3_rlad.plot: learning curves and diagnostics of the finished runs, and its one-line refusals."""

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml
from matplotlib.image import imread

from sb3_rlad.plot import find_runs, main
from sb3_rlad.zoo.runs import run_slug

DATASET = "sb3-rlad/pendulum/random-v0"


def fake_run(log_folder: Path, algo: str, run_id: int, seed: int, ent_coef: bool = True) -> Path:
    """A finished run folder with what the plot reads: evaluations, progress and the seed"""
    folder = log_folder / algo / f"{run_slug(DATASET)}_{run_id}"
    folder.mkdir(parents=True)
    steps = np.array([100, 200, 300])
    scores = np.full((3, 2), 10.0 * seed)
    np.savez(folder / "evaluations.npz", timesteps=steps, results=scores, ep_lengths=np.full((3, 2), 200),
             normalized_scores=scores)  # fmt: skip
    progress = {"time/total_timesteps": steps, "train/mean_q": steps / 10 + seed}
    if ent_coef:
        progress["train/ent_coef"] = np.full(3, 0.05)
    pd.DataFrame(progress).to_csv(folder / "progress.csv", index=False)
    (folder / "args.yml").write_text(yaml.safe_dump({"seed": seed, "env": DATASET}))
    return folder


def test_every_finished_run_of_each_algorithm_is_plotted(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    runs = [
        fake_run(tmp_path, "rlad_sac", 1, 0),
        fake_run(tmp_path, "rlad_sac", 2, 1),
        fake_run(tmp_path, "td3_bc", 1, 0, False),
    ]
    (tmp_path / "rlad_sac" / f"{run_slug(DATASET)}_3.partial").mkdir()  # unfinished: left out
    found = find_runs(tmp_path, ["rlad_sac", "td3_bc"], [DATASET])
    assert [(algo, seed, folder) for algo, _, seed, folder in found] == [
        ("rlad_sac", 0, runs[0]), ("rlad_sac", 1, runs[1]), ("td3_bc", 0, runs[2])]  # fmt: skip
    for name in ("curves.png", "curves.svg"):
        output = main(["-f", str(tmp_path), "--algos", "rlad_sac,td3_bc", "--env", DATASET, "-o", str(tmp_path / name)])
        assert "3 runs plotted" in capsys.readouterr().out
    # A column for the dataset, a row for the score and one per diagnostic some run logs
    height, width, _ = imread(tmp_path / "curves.png").shape
    assert (width, height) == (500, 3 * 320)
    assert (tmp_path / "curves.svg").read_text().lstrip().startswith("<?xml") and output.suffix == ".svg"


@pytest.mark.parametrize(
    ("arguments", "message"),
    [
        (["--algos", "bc", "-o", "curves.png"], "No finished run of bc on"),
        (["--algos", "rlad_sac", "-o", "curves.jpg"], "-o must end in one of .png, .svg, .pdf, got 'curves.jpg'"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], arguments: list[str], message: str
) -> None:
    fake_run(tmp_path, "rlad_sac", 1, 0)
    with pytest.raises(SystemExit) as exit_info:
        main(["-f", str(tmp_path), "--env", DATASET, *arguments])
    err = capsys.readouterr().err.strip()
    assert exit_info.value.code == 2 and len(err.splitlines()) == 1 and message in err
    assert not list(tmp_path.glob("curves.*"))
