"""The Q-value analysis toolkit: OOD extraction, Q_difference arithmetic, figures and the command line."""

import subprocess
import sys
from pathlib import Path

import cloudpickle
import gymnasium as gym
import numpy as np
import pandas as pd
import pytest
import torch as th
from stable_baselines3 import SAC

from sb3_rlad.analysis import (
    MCDropoutAutoencoder,
    OODExtractor,
    OODResult,
    QFunction,
    StateActionSet,
    action_ranking_table,
    algorithm_class,
    dataset_pairs,
    load_model,
    load_qstar,
    pendulum_q_table,
    plot_pendulum_q,
    plot_tsne,
    plot_weight_q_difference,
    q_difference_table,
    random_policy_pairs,
    steps_to_termination,
    summary_markdown,
    summary_table,
    tsne_table,
)
from sb3_rlad.analysis.__main__ import main
from sb3_rlad.bc import BC
from sb3_rlad.common.offline_buffer import DatasetTransforms, OfflineReplayBuffer
from sb3_rlad.common.safe_load import UnsafeModelFileError
from sb3_rlad.datasets import make_pendulum_dataset
from sb3_rlad.rlad import score_weighting
from sb3_rlad.rlad_sac import RLADSAC
from sb3_rlad.sac import OfflineSAC

from helpers import DETECTOR_FIT, SMALL_SVDD, small_net

# A critic without hidden layers: each Q-network is one Linear layer, Q = w . [obs, scaled action] + b
LINEAR_CRITIC = {"net_arch": {"pi": [8], "qf": []}}


def gaussian_pairs(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
    observations = rng.normal(size=(n, 3)).astype(np.float32)
    actions = np.clip(0.3 * rng.normal(size=(n, 1)), -1, 1).astype(np.float32)
    return observations, actions


def linear_sac(env: gym.Env | str, seed: int, weights: list[tuple[list[float], float]]) -> SAC:
    """An SB3 SAC whose Q-networks are the given linear functions (weights, bias) of [obs, scaled action]."""
    model = SAC("MlpPolicy", env, policy_kwargs={**LINEAR_CRITIC, "n_critics": len(weights)}, seed=seed, device="cpu")
    with th.no_grad():
        for q_net, (weight, bias) in zip(model.critic.q_networks, weights, strict=True):
            layer = q_net.get_submodule("0")
            assert isinstance(layer, th.nn.Linear)
            layer.weight.copy_(th.tensor([weight]))
            layer.bias.fill_(bias)
    return model


def test_ood_extractor_flags_a_planted_cluster_and_not_the_distribution() -> None:
    rng = np.random.default_rng(0)
    extractor = OODExtractor(
        autoencoder=MCDropoutAutoencoder(hidden_sizes=(16,), mc_samples=20), fit_kwargs={"epochs": 5}, seed=0
    ).fit(*gaussian_pairs(rng, 2000))
    assert extractor.max_train_variance is not None
    assert extractor.threshold == pytest.approx(10.0 * extractor.max_train_variance)
    held_out = gaussian_pairs(rng, 500)
    cluster = ((15.0 + 0.3 * rng.normal(size=(100, 3))).astype(np.float32), np.ones((100, 1), np.float32))
    assert not extractor.is_ood(*held_out).any()
    assert extractor.is_ood(*cluster).all()
    # The same masks for the same seed and inputs
    np.testing.assert_array_equal(extractor.variances(*held_out), extractor.variances(*held_out))
    mixed = [np.concatenate(parts) for parts in zip(held_out, cluster, strict=True)]
    np.testing.assert_array_equal(np.flatnonzero(extractor.is_ood(*mixed)), np.arange(500, 600))


def test_ood_extractor_rejects_bad_settings() -> None:
    with pytest.raises(ValueError, match="threshold_factor"):
        OODExtractor(threshold_factor=0.0)
    with pytest.raises(ValueError, match="dropout"):
        MCDropoutAutoencoder(dropout=0.0)
    with pytest.raises(ValueError, match="mc_samples"):
        MCDropoutAutoencoder(mc_samples=1)
    with pytest.raises(RuntimeError, match="not fitted"):
        _ = OODExtractor().threshold


def test_ood_result_round_trip(tmp_path: Path) -> None:
    pairs = StateActionSet("D_ood", np.ones((3, 2), np.float32), np.zeros((3, 1), np.float32))
    OODResult(pairs, np.array([1.0, 2.0, 3.0]), 0.5, 0.05, 10).save(tmp_path / "ood")  # ".npz" added, as np.savez does
    assert [file.name for file in tmp_path.iterdir()] == ["ood.npz"]  # and no temporary left
    loaded = OODResult.load(tmp_path / "ood.npz")
    np.testing.assert_array_equal(loaded.ood.observations, pairs.observations)
    assert (loaded.threshold, loaded.max_train_variance, loaded.n_candidates) == (0.5, 0.05, 10)


def test_q_difference_against_a_hand_computation() -> None:
    # The model sees normalized observations and rewards scaled by 2; the Q* proxy acts in [-4, 4], the model in [-2, 2].
    obs_mean, obs_std = np.array([0.5, -0.5, 1.0], np.float32), np.array([2.0, 1.0, 4.0], np.float32)
    model_weights = [([1.0, 2.0, 3.0, 4.0], 0.5), ([0.0, -1.0, 1.0, 2.0], -1.0)]
    model = linear_sac("Pendulum-v1", 0, model_weights)
    transforms = DatasetTransforms(obs_mean, obs_std, reward_scale=2.0).to_dict()
    model.dataset_transforms = transforms  # type: ignore[attr-defined]
    star_weights = [([1.0, 0.0, 0.0, 1.0], 0.0), ([2.0, 0.0, 1.0, -1.0], 1.0)]
    wide_actions = gym.wrappers.RescaleAction(gym.make("Pendulum-v1"), np.float32(-4.0), np.float32(4.0))
    q_star = linear_sac(wide_actions, 1, star_weights)
    rng = np.random.default_rng(1)
    observations = rng.normal(size=(7, 3)).astype(np.float32)
    actions = rng.uniform(-2, 2, size=(7, 1)).astype(np.float32)

    def hand_q(weights: list[tuple[list[float], float]], inputs: np.ndarray) -> np.ndarray:
        return np.stack([inputs @ np.array(weight) + bias for weight, bias in weights])

    model_inputs = np.concatenate([(observations - obs_mean) / obs_std, actions / 2.0], axis=1)
    expected_q = hand_q(model_weights, model_inputs).min(axis=0) / 2.0
    expected_q_star = hand_q(star_weights, np.concatenate([observations, actions / 4.0], axis=1)).min(axis=0)
    sets = [StateActionSet("D", observations[:4], actions[:4]), StateActionSet("D_ood", observations[4:], actions[4:])]
    table = q_difference_table({"model": QFunction(model)}, QFunction(q_star), sets)

    np.testing.assert_allclose(table["q"], expected_q, rtol=1e-5)
    np.testing.assert_allclose(table["q_star"], expected_q_star, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(table["q_difference"], expected_q - expected_q_star, rtol=1e-5, atol=1e-6)
    assert table["weight"].isna().all() and list(table["set"]) == ["D"] * 4 + ["D_ood"] * 3
    mean_q = QFunction(model, reduce="mean")(observations, actions)
    np.testing.assert_allclose(mean_q, hand_q(model_weights, model_inputs).mean(axis=0) / 2.0, rtol=1e-5)

    summary = summary_table(table)
    differences = expected_q - expected_q_star
    for set_name, rows in (("D", slice(0, 4)), ("D_ood", slice(4, 7))):
        row = summary.loc[("model", set_name)]
        assert row["n"] == rows.stop - rows.start
        assert row["mean_q_difference"] == pytest.approx(differences[rows].mean(), rel=1e-5)
        assert row["mean_abs_q_difference"] == pytest.approx(np.abs(differences[rows]).mean(), rel=1e-5)
        assert row["frac_overestimated"] == pytest.approx((differences[rows] > 0).mean())


def test_summary_table_by_hand() -> None:
    table = pd.DataFrame(
        {"model": "m", "set": "D", "q": [1.0, 2.0, 0.0], "q_star": [0.0, 3.0, 0.5], "weight": [1.0, 0.5, 0.0]}
    )
    summary = summary_table(table.assign(q_difference=table["q"] - table["q_star"])).loc[("m", "D")]
    assert summary["mean_q_difference"] == pytest.approx(-0.5 / 3)
    assert summary["mean_abs_q_difference"] == pytest.approx(2.5 / 3)
    assert summary["frac_overestimated"] == pytest.approx(1 / 3)
    assert summary["mean_weight"] == pytest.approx(0.5)


def test_the_pairs_before_a_termination_count_down_to_it() -> None:
    # Episodes of 3 (terminated), 2 (truncated) and 4 (terminated) steps
    ends = np.array([0, 0, 1, 0, 0, 0, 0, 0, 1], bool), np.array([0, 0, 0, 0, 1, 0, 0, 0, 0], bool)
    observations = np.arange(18, dtype=np.float32).reshape(9, 2)
    box = gym.spaces.Box(-100.0, 100.0, (2,), np.float32)
    buffer = OfflineReplayBuffer.from_arrays(
        observations=observations, actions=np.zeros((9, 1), np.float32), rewards=np.zeros(9, np.float32),
        next_observations=observations + 1, terminations=ends[0], truncations=ends[1], observation_space=box,
        action_space=gym.spaces.Box(-2.0, 2.0, (1,), np.float32), device="cpu",
    )  # fmt: skip
    np.testing.assert_array_equal(steps_to_termination(buffer), [3, 2, 1, np.inf, np.inf, 4, 3, 2, 1])
    last_two = dataset_pairs(buffer, before_termination=2)
    np.testing.assert_array_equal(last_two.observations, observations[[1, 2, 7, 8]])
    drawn = dataset_pairs(buffer, 3, seed=1, before_termination=2)
    assert len(drawn) == 3 and np.isin(drawn.observations[:, 0], observations[[1, 2, 7, 8], 0]).all()
    with pytest.raises(ValueError, match="before_termination must be at least 1 step, got 0"):
        dataset_pairs(buffer, before_termination=0)


def test_action_ranking_of_a_critic_against_itself_and_its_mirror() -> None:
    obs_mean, obs_std = np.array([0.5, -0.5, 1.0], np.float32), np.array([2.0, 1.0, 4.0], np.float32)
    q_star_model = linear_sac("Pendulum-v1", 0, [([1.0, -2.0, 0.5, 3.0], 0.5)])
    q_star_model.dataset_transforms = DatasetTransforms(obs_mean, obs_std).to_dict()  # type: ignore[attr-defined]
    mirror = linear_sac("Pendulum-v1", 0, [([-1.0, 2.0, -0.5, -3.0], -0.5)])  # the same actor, Q negated
    mirror.policy.actor.load_state_dict(q_star_model.policy.actor.state_dict())
    mirror.dataset_transforms = q_star_model.dataset_transforms  # type: ignore[attr-defined]
    rng = np.random.default_rng(2)
    observations = rng.normal(size=(40, 3)).astype(np.float32)
    actions = rng.uniform(-2, 2, size=(40, 1)).astype(np.float32)
    pairs = StateActionSet("D", observations, actions)
    q_star = QFunction(q_star_model)

    greedy = q_star.policy_actions(observations)
    expected_greedy, _ = q_star_model.predict((observations - obs_mean) / obs_std, deterministic=True)
    np.testing.assert_allclose(greedy, expected_greedy, rtol=1e-5, atol=1e-6)
    advantage = 3.0 * (greedy[:, 0] - actions[:, 0]) / 2.0  # the action's weight times the rescaled difference

    table = action_ranking_table({"itself": q_star, "mirror": QFunction(mirror)}, q_star, [pairs])
    itself, mirrored = table.loc[("itself", "D")], table.loc[("mirror", "D")]
    assert itself["n"] == mirrored["n"] == 40
    assert itself["mean_action_gap"] == pytest.approx(np.abs(greedy - actions).mean() / 2.0, rel=1e-5)
    assert itself["mean_advantage"] == pytest.approx(advantage.mean(), rel=1e-4)
    assert itself["mean_advantage_star"] == pytest.approx(advantage.mean(), rel=1e-4)
    assert mirrored["mean_advantage"] == pytest.approx(-advantage.mean(), rel=1e-4)
    assert itself["frac_preferred"] == pytest.approx((advantage > 0).mean())
    assert mirrored["frac_preferred"] == pytest.approx(1.0 - (advantage > 0).mean())
    assert (itself["rank_correlation"], itself["frac_same_sign"]) == (pytest.approx(1.0), 1.0)
    assert (mirrored["rank_correlation"], mirrored["frac_same_sign"]) == (pytest.approx(-1.0), 0.0)
    markdown = summary_markdown(table).splitlines()
    assert markdown[0].startswith("| model | set | n | mean_action_gap |") and markdown[2].startswith("| itself | D | 40 | ")


@pytest.fixture
def pendulum_buffer() -> OfflineReplayBuffer:
    make_pendulum_dataset(n_steps=400, seed=0)
    return OfflineReplayBuffer.from_minari("sb3-rlad/pendulum/random-v0", device="cpu")


@pytest.fixture
def rlad_model(pendulum_buffer: OfflineReplayBuffer) -> RLADSAC:
    model = RLADSAC("MlpPolicy", dataset=pendulum_buffer, setting="paper", detector_kwargs=SMALL_SVDD,
                    detector_fit_kwargs=DETECTOR_FIT, policy_kwargs=small_net(), seed=0, device="cpu")  # fmt: skip
    model.fit_detector()
    return model


def test_weights_are_the_rlad_models_and_lent_to_the_others(pendulum_buffer: OfflineReplayBuffer, rlad_model: RLADSAC) -> None:
    everything = dataset_pairs(pendulum_buffer)
    np.testing.assert_allclose(everything.actions, 2.0 * pendulum_buffer.actions.numpy(), rtol=1e-6)  # raw torques
    pairs = dataset_pairs(pendulum_buffer, 50, seed=0)
    assert len(pairs) == 50 and np.isin(pairs.observations[:, 2], everything.observations[:, 2]).all()
    assert rlad_model.detector is not None
    detector = rlad_model.detector
    expected = score_weighting(detector, w_max=rlad_model.w_max)(
        detector.score(pairs.observations, pairs.actions / 2.0)
    ).numpy()
    sac = OfflineSAC("MlpPolicy", dataset=pendulum_buffer, policy_kwargs=small_net(), seed=0, device="cpu")
    q_functions = {"RLAD": QFunction(rlad_model), "SAC": QFunction(sac)}
    table = q_difference_table(q_functions, QFunction(sac), [pairs])
    for label in q_functions:
        rows = table[table["model"] == label]
        np.testing.assert_allclose(rows["weight"], expected, rtol=1e-5)
        assert set(rows["weight_source"]) == {"RLAD"}
    assert expected.min() < 1.0  # the weighting discounts some pairs
    with pytest.raises(ValueError, match="names no RLAD model"):
        q_difference_table(q_functions, QFunction(sac), [pairs], reference_weights="SAC")


def test_bad_models_and_inputs_are_refused(pendulum_buffer: OfflineReplayBuffer) -> None:
    with pytest.raises(ValueError, match="has no critic"):
        QFunction(BC("MlpPolicy", dataset=pendulum_buffer, device="cpu"))
    q_function = QFunction(SAC("MlpPolicy", "Pendulum-v1", policy_kwargs=small_net(), device="cpu"))
    with pytest.raises(ValueError, match=r"observations must have shape \(n, \*\(3,\)\)"):
        q_function(np.zeros((2, 4), np.float32), np.zeros((2, 1), np.float32))
    with pytest.raises(ValueError, match="actions must have shape"):
        q_function(np.zeros((2, 3), np.float32), np.zeros((3, 1), np.float32))
    with pytest.raises(ValueError, match="only an RLAD model has weights"):
        q_function.weights(np.zeros((2, 3), np.float32), np.zeros((2, 1), np.float32))
    with pytest.raises(ValueError, match="Unknown algorithm 'cq'"):
        algorithm_class("cq")
    assert algorithm_class("stable_baselines3.SAC") is SAC


def test_sb3_zips_are_unpickled_only_when_trusted(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    SAC("MlpPolicy", "Pendulum-v1", policy_kwargs=small_net(), seed=0, device="cpu").save(tmp_path / "sb3.zip")
    path = tmp_path / "sb3.zip"
    with monkeypatch.context() as patched:
        patched.setattr(cloudpickle, "loads", lambda *_args, **_kwargs: pytest.fail("unpickled an untrusted zip"))
        with pytest.raises(UnsafeModelFileError, match=r"Stable-Baselines3's SAC.load\(\), which unpickles"):
            load_qstar(path)
        with pytest.raises(UnsafeModelFileError, match="--trust-files"):
            load_model("stable_baselines3.SAC", path)
    assert load_qstar(path, trusted=True).observation_space.shape == (3,)
    assert isinstance(load_model("stable_baselines3.SAC", path, trusted=True), SAC)


def test_random_policy_pairs_stay_in_the_env(pendulum_buffer: OfflineReplayBuffer) -> None:
    pairs = random_policy_pairs(pendulum_buffer, 250, seed=3)
    assert len(pairs) == 400  # two whole 200-step episodes
    assert np.abs(pairs.actions).max() <= 2.0 and np.abs(pairs.actions).max() > 1.0  # raw torques, not rescaled
    np.testing.assert_allclose(np.linalg.norm(pairs.observations[:, :2], axis=1), 1.0, rtol=1e-5)


def test_weight_figure_writes_png_and_csv(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    n = 200
    table = pd.DataFrame({"model": np.repeat(["RLAD", "CQL"], n), "set": np.tile(np.repeat(["D", "D_ood"], n // 2), 2),
                          "q": rng.normal(size=2 * n), "q_star": 0.0, "weight": rng.uniform(0, 1, 2 * n),
                          "weight_source": "RLAD"})  # fmt: skip
    table["q_difference"] = table["q"] - table["q_star"]
    table.loc[table["model"] == "CQL", ["weight", "weight_source"]] = (np.nan, "")
    path = plot_weight_q_difference(table, tmp_path / "figures" / "weights.png")
    assert path.stat().st_size > 5_000
    written = pd.read_csv(path.with_suffix(".csv"))
    np.testing.assert_allclose(written["q_difference"], table["q_difference"], rtol=1e-5)  # 6 significant digits
    assert list(written["model"]) == list(table["model"])
    assert sorted(item.name for item in path.parent.iterdir()) == ["weights.csv", "weights.png"], "no partial files left"


def test_the_figure_modules_leave_matplotlib_backend_alone() -> None:
    """A notebook keeps its inline plots after importing the toolkit."""
    code = (
        "import matplotlib; matplotlib.use('svg'); import sb3_rlad.analysis.figures, sb3_rlad.zoo.aggregate; "
        "print(matplotlib.get_backend())"
    )
    assert subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip() == "svg"


def test_tsne_figure_embeds_both_sets(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    normal = StateActionSet("D", *gaussian_pairs(rng, 80))
    far = StateActionSet("D_ood", normal.observations[:30] + 10.0, normal.actions[:30])
    table = tsne_table([normal, far], gym.spaces.Box(-1.0, 1.0, (1,)), n_per_set=50, perplexity=5.0, seed=0)
    assert table["set"].value_counts().to_dict() == {"D": 50, "D_ood": 30}
    centres = table.groupby("set")[["x", "y"]].mean()
    spread = table.groupby("set")[["x", "y"]].std().to_numpy().max()
    assert np.linalg.norm(centres.loc["D"] - centres.loc["D_ood"]) > spread  # the far cluster embeds apart
    path = plot_tsne(table, tmp_path / "tsne.png")
    assert path.stat().st_size > 5_000 and len(pd.read_csv(path.with_suffix(".csv"))) == 80
    with pytest.raises(ValueError, match="perplexity"):
        tsne_table([normal], gym.spaces.Box(-1.0, 1.0, (1,)), n_per_set=10, perplexity=30.0)


def test_pendulum_grids_are_the_q_function_on_the_angle(tmp_path: Path) -> None:
    weights = [([1.0, 2.0, 0.5, 3.0], 0.0), ([1.0, 2.0, 0.5, 3.0], 1.0)]
    q_functions = {
        "a": QFunction(linear_sac("Pendulum-v1", 0, weights)),
        "b": QFunction(linear_sac("Pendulum-v1", 1, weights[::-1])),
    }
    table = pendulum_q_table(q_functions, n_points=5, action=1.0, velocity=2.0)
    assert len(table) == 2 * 2 * 25
    angle, value = table["angle"].to_numpy(), table["value"].to_numpy()
    velocity = np.where(table["grid"] == "velocity", value, 2.0)
    torque = np.where(table["grid"] == "velocity", 1.0, value)
    expected = np.cos(angle) + 2.0 * np.sin(angle) + 0.5 * velocity + 3.0 * torque / 2.0
    np.testing.assert_allclose(table["q"], expected, rtol=1e-5, atol=1e-5)
    assert set(table.loc[table["grid"] == "action", "value"]) == {-2.0, -1.0, 0.0, 1.0, 2.0}
    assert table.groupby("grid")["fixed"].unique().to_dict() == {"action": [2.0], "velocity": [1.0]}
    path = plot_pendulum_q(table, tmp_path / "pendulum_q.png")
    assert path.stat().st_size > 5_000 and len(pd.read_csv(path.with_suffix(".csv"))) == len(table)


@pytest.mark.parametrize(
    ("flags", "message"),
    [
        (["--random-steps", "0"], "error: n_steps must be at least 1, got 0"),  # after the autoencoder's fit before
        (["--num-threads", "0"], "error: --num-threads must be a whole number >= 1, or -1 for torch's default, got 0"),
    ],
)
def test_the_ood_command_refuses_counts_before_it_fits(
    flags: list[str],
    message: str,
    pendulum_buffer: OfflineReplayBuffer,
    tmp_path: Path,
    capsys: pytest.CaptureFixture,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setattr(OODExtractor, "fit", lambda *args: pytest.fail("the autoencoder was fitted"))
    capsys.readouterr()
    assert main(["ood", "--dataset", "sb3-rlad/pendulum/random-v0", "-o", str(tmp_path / "out"), *flags]) == 2
    err = capsys.readouterr().err
    assert err == f"{message}\n"
    assert not (tmp_path / "out").exists()


def test_command_line(
    tmp_path: Path, pendulum_buffer: OfflineReplayBuffer, rlad_model: RLADSAC, capsys: pytest.CaptureFixture
) -> None:
    rlad_model.save(tmp_path / "rlad.zip")
    sac = OfflineSAC("MlpPolicy", dataset=pendulum_buffer, policy_kwargs=small_net(), seed=1, device="cpu")
    sac.save(tmp_path / "sac.zip")
    SAC("MlpPolicy", "Pendulum-v1", policy_kwargs=small_net(), seed=2, device="cpu").save(tmp_path / "qstar.zip")
    qstar = str(tmp_path / "qstar.zip")
    models = [f"RLAD-SAC=rlad_sac:{tmp_path / 'rlad.zip'}", f"sac:{tmp_path / 'sac.zip'}"]
    ood = ["--random-steps", "200", "--epochs", "1", "--mc-samples", "5", "--threshold-factor", "0.1"]
    dataset = ["--dataset", "sb3-rlad/pendulum/random-v0"]
    out = tmp_path / "out"
    assert main(["qrank", *dataset, "--models", *models, "--qstar", qstar, "-o", str(out)]) == 2
    assert "SAC.load(), which unpickles the file" in capsys.readouterr().err and not out.exists()
    assert main(["qdiff", *dataset, "--models", *models, "--qstar", qstar, "--trust-files", "--n-normal", "100",
                 *ood, "-o", str(out)]) == 0  # fmt: skip
    summary = pd.read_csv(out / "qdiff_summary.csv")
    n_ood = len(OODResult.load(out / "ood.npz").ood)
    assert 0 < n_ood < 200
    assert set(zip(summary["model"], summary["set"], strict=True)) == {
        (m, s) for m in ("RLAD-SAC", "sac") for s in ("D", "D_ood")
    }
    assert summary.set_index(["model", "set"]).loc[("sac", "D_ood"), "n"] == n_ood
    assert (out / "qdiff_weights.png").stat().st_size > 0 and (out / "qdiff_summary.md").read_text().startswith("| model")
    assert main(["qrank", *dataset, "--models", *models, "--qstar", qstar, "--trust-files", "--n-normal", "100",
                 "-o", str(out)]) == 0  # fmt: skip
    ranking = pd.read_csv(out / "qrank.csv")  # Pendulum never terminates: D alone
    assert list(zip(ranking["model"], ranking["set"], strict=True)) == [("RLAD-SAC", "D"), ("sac", "D")]
    assert (ranking["n"] == 100).all() and ranking["rank_correlation"].between(-1, 1).all()
    assert (
        main(["tsne", *dataset, "--ood", str(out / "ood.npz"), "--n-per-set", "50", "--perplexity", "5", "-o", str(out)]) == 0
    )
    assert len(pd.read_csv(out / "tsne.csv")) == 50 + min(50, n_ood)
    assert main(["pendulum-q", "--qstar", qstar, "--trust-files", "--models", *models, "--points", "4", "-o", str(out)]) == 0
    assert set(pd.read_csv(out / "pendulum_q.csv")["model"]) == {"online SAC (Q*)", "RLAD-SAC", "sac"}
    capsys.readouterr()
    assert main(["pendulum-q", "--models", "rlad_sac", "-o", str(out)]) == 2
    assert "[LABEL=]ALGO:PATH" in capsys.readouterr().err
    assert main(["pendulum-q", "--models", f"x=sac:{tmp_path / 'missing.zip'}", "-o", str(out)]) == 2
