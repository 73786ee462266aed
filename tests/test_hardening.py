"""Bad input and hostile files: each is refused with a message that names what to change."""

from pathlib import Path

import pytest

from sb3_rlad.rlad_sac import RLADSAC

from helpers import Bandit, bandit_dataset, small_net


def test_a_file_named_like_a_detector_does_not_replace_it(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "deep_svdd").write_text("not a detector")
    model = RLADSAC("MlpPolicy", Bandit(), dataset=bandit_dataset(noise=0.5, n=100), device="cpu", policy_kwargs=small_net())
    assert model.detector_name == "deep_svdd" and model.detector is None


def test_a_dataset_without_an_env_says_how_to_give_one() -> None:
    with pytest.raises(ValueError, match=r"names no environment: pass the model an env= \(an environment or its id\)"):
        RLADSAC("MlpPolicy", dataset=bandit_dataset(noise=0.5, n=100), device="cpu")
