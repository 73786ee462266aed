"""The RL-Zoo-style tools: config parsing, python -m sb3_rlad.train / evaluate, resume, run folders."""

from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest
import yaml

from sb3_rlad import evaluate, train
from sb3_rlad.common.overrides import ConfigError, parse_value
from sb3_rlad.datasets import PENDULUM_DATASET_ID, make_pendulum_dataset
from sb3_rlad.rlad import RLADMixin
from sb3_rlad.rlad.setting import terminal_share
from sb3_rlad.rlad_sac import RLADSAC
from sb3_rlad.zoo import experiment
from sb3_rlad.zoo.algos import ALGOS
from sb3_rlad.zoo.config import RUN_KEYS, ZOO_CONFIGS, model_kwargs, read_entry, resolve_hyperparams, save_yaml
from sb3_rlad.zoo.runs import find_run, list_runs

from helpers import Bandit, bandit_dataset

SLUG = "sb3-rlad-pendulum-random-v0"
TINY: dict[str, Any] = {
    "n_timesteps": 1000,
    "policy": "MlpPolicy",
    "batch_size": 64,
    "policy_kwargs": "dict(net_arch=[32, 32])",
    "setting": "paper",
    "detector_kwargs": {"hidden_sizes": [16], "rep_dim": 4},
    "detector_fit_kwargs": {"epochs": 1},
}
PAPER_TASKS = [
    *(
        f"mini-d4rl/{env}/{level}-v0"
        for env in ("hopper", "walker2d", "halfcheetah")
        for level in ("medium", "medium-replay", "medium-expert")
    ),
    *(f"D4RL/{env}/{level}-v2" for env in ("pen", "hammer", "door", "relocate") for level in ("human", "cloned")),
    PENDULUM_DATASET_ID,
]


@pytest.fixture
def conf(tmp_path: Path) -> Path:
    """A tiny hyperparameter file for the Pendulum dataset (also built here)."""
    make_pendulum_dataset(n_steps=2000, seed=0)
    path = tmp_path / "tiny.yml"
    path.write_text(yaml.safe_dump({"default": TINY}))
    return path


def train_args(conf: Path, logs: Path, *extra: str) -> list[str]:
    return ["--algo", "rlad_sac", "--env", PENDULUM_DATASET_ID, "-n", "200", "--eval-freq", "100", "--eval-episodes", "2",
            "-f", str(logs), "--seed", "0", "-conf", str(conf), "--verbose", "0", *extra]  # fmt: skip


@pytest.mark.parametrize(
    ("text", "value"),
    [
        ("3e-4", 3e-4),
        ("-2", -2),
        ("auto", "auto"),
        ("logs/detector.pt", "logs/detector.pt"),
        ("lin_7.3e-4", "lin_7.3e-4"),
        ("None", None),
        ("[256, 256]", [256, 256]),
        ("dict(net_arch=[64, 64], activation_fn=nn.ReLU)", {"net_arch": [64, 64], "activation_fn": "nn.ReLU"}),
        (
            "dict(net_arch=dict(pi=[64], qf=[400, 300]), n_critics=(2))",
            {"net_arch": {"pi": [64], "qf": [400, 300]}, "n_critics": 2},
        ),
        ("{'hidden_sizes': (16,), 'rep_dim': 4}", {"hidden_sizes": (16,), "rep_dim": 4}),
    ],
)
def test_safe_parser_reads_literals(text: str, value: Any) -> None:
    assert parse_value(text) == value


@pytest.mark.parametrize(
    "text",
    ["__import__('os').system('true')", "dict(a=open('f'))", "dict(**kwargs)", "[x for x in range(3)]", "dict(a=1",
     "(lambda: 0)()", "{**a}", "dict(a=[1, 2][0])"],
)  # fmt: skip
def test_safe_parser_rejects_code(text: str) -> None:
    with pytest.raises(ConfigError, match=r"Cannot (use|parse)"):
        parse_value(text)


def test_unknown_and_online_keys_are_named(conf: Path) -> None:
    with pytest.raises(ConfigError, match=r"Unknown hyperparameter 'learning_rat' for rlad_td3 \(RLADTD3\).*'learning_rate'"):
        resolve_hyperparams("rlad_td3", PENDULUM_DATASET_ID, conf, {"learning_rat": 1e-3})
    with pytest.raises(ConfigError, match=r"Unknown hyperparameter 'detector_fit_kwargs' for sac \(OfflineSAC\)"):
        resolve_hyperparams("sac", PENDULUM_DATASET_ID, conf)
    with pytest.raises(ConfigError, match=r"'train_freq' of rlad_sac needs environment interaction"):
        resolve_hyperparams("rlad_sac", PENDULUM_DATASET_ID, conf, {"train_freq": 4})
    with pytest.raises(ConfigError, match=r"'policy_kwargs' of rlad_sac must be a mapping"):
        resolve_hyperparams("rlad_sac", PENDULUM_DATASET_ID, conf, {"policy_kwargs": "[64, 64]"})


def test_resolution_order_and_defaults(conf: Path) -> None:
    hyperparams = resolve_hyperparams("rlad_sac", PENDULUM_DATASET_ID, conf, {"learning_rate": 1e-3})
    assert hyperparams["learning_rate"] == 1e-3  # override
    assert hyperparams["policy_kwargs"] == {"net_arch": [32, 32]}  # the file's dict(...) string, parsed
    assert hyperparams["gamma"] == 0.99 and hyperparams["w_max"] == 1.0  # the class defaults
    assert hyperparams["dataset"] == PENDULUM_DATASET_ID
    assert list(hyperparams) == sorted(hyperparams)


@pytest.mark.parametrize("algo", sorted(ALGOS))
def test_zoo_configs_cover_the_paper_tasks(algo: str) -> None:
    entries = yaml.safe_load((ZOO_CONFIGS / f"{algo}.yml").read_text())
    assert set(entries) == {"default", *PAPER_TASKS}
    own = {"rebrac": (1024, 1e-3, [256, 256, 256])}  # ReBRAC's recipe: large batches, deeper networks
    batch_size, learning_rate, net_arch = own.get(algo, (256, 3e-4, [256, 256]))
    for key in entries:
        hyperparams = resolve_hyperparams(algo, key)
        assert hyperparams["batch_size"] == batch_size
    mujoco = resolve_hyperparams(algo, "mini-d4rl/hopper/medium-expert-v0")
    assert mujoco["n_timesteps"] == 1_000_000
    assert mujoco["dataset"] == ["mini-d4rl/hopper/medium-v0", "mini-d4rl/hopper/expert-v0"]
    if algo not in ("crossq", "rlad_crossq"):  # CrossQ keeps its own architecture and learning rate
        assert mujoco["learning_rate"] == learning_rate and mujoco["policy_kwargs"]["net_arch"] == net_arch


RLAD_HOSTS = ("rlad_sac", "rlad_td3", "rlad_tqc", "rlad_crossq", "rlad_cql", "rlad_bear")
# What a zoo entry may not set for one dataset or family alone
RLAD_TERMS = (
    "setting", "detector", "detector_kwargs", "detector_fit_kwargs", "detector_best_episodes", "weight_fn", "w_max",
    "calibration", "actor_weighting", "actor_penalty", "actor_penalty_floor", "target_penalty", "target_penalty_clip",
    "normalize_observations", "ent_coef", "finetune_kwargs", "dataset_kwargs",
)  # fmt: skip


@pytest.mark.parametrize("algo", [*RLAD_HOSTS, "rlad_sac_paper", "spot", "sac_rnd"])
def test_no_zoo_entry_differs_from_default_in_an_rlad_term(algo: str) -> None:
    default = resolve_hyperparams(algo, "default")
    for key in yaml.safe_load((ZOO_CONFIGS / f"{algo}.yml").read_text()):
        entry = resolve_hyperparams(algo, key)
        different = {term: entry[term] for term in RLAD_TERMS if term in entry and entry[term] != default[term]}
        assert not different, f"{algo} {key}"


@pytest.mark.parametrize("algo", RLAD_HOSTS)
def test_the_plain_constructor_builds_the_zoo_default(algo: str) -> None:
    """Every RLAD term of the zoo's default entry is the class's own default; RLADSAC's host values are SB3's SAC
    defaults too, so that its plain constructor is the zoo's entry whole (the other hosts' zoo entries take the D4RL
    protocol's learning rate and networks where SB3's online defaults differ)."""
    dataset = bandit_dataset(noise=0.3, n=300)
    hyperparams = resolve_hyperparams(algo, "default")
    zoo = ALGOS[algo](env=Bandit(), dataset=dataset, device="cpu", seed=0, **model_kwargs(hyperparams))
    plain = ALGOS[algo]("MlpPolicy", Bandit(), dataset=dataset, device="cpu", seed=0)
    compared = set(RLAD_TERMS) - {"finetune_kwargs", "dataset_kwargs"}
    if algo == "rlad_sac":
        compared |= {key for key in read_entry(algo, "default") if key not in (*RUN_KEYS, "policy", "policy_kwargs")}
        assert str(plain.policy) == str(zoo.policy)  # the same networks (SAC's default net_arch is [256, 256])
    for name in compared:
        if hasattr(zoo, name):
            assert getattr(plain, name) == getattr(zoo, name), name
    assert plain.dataset.transforms.to_dict() == zoo.dataset.transforms.to_dict()


def test_the_recommended_setting_reads_the_share_of_terminations() -> None:
    """Data whose episodes mostly end in a termination get the strong pull and the small entropy coefficient."""
    falls, time_limits = bandit_dataset(noise=0.3, n=300), bandit_dataset(noise=0.3, n=300, terminal=False)
    assert terminal_share(falls.stats) == 1.0 and terminal_share(time_limits.stats) == 0.0
    strong, light = (RLADSAC("MlpPolicy", Bandit(), dataset=data, device="cpu") for data in (falls, time_limits))
    assert (strong.actor_penalty, strong.ent_coef, light.actor_penalty, light.ent_coef) == (1.0, 0.01, 0.1, 0.05)
    for model in (strong, light):
        assert (model.detector_name, model.detector_kwargs, model.weight_fn) == (
            "action_density",
            {"atanh_actions": True},
            "none",
        )
        assert model.detector_best_episodes == 0.5 and model.dataset.transforms.obs_mean is not None
    # Given values win; the paper's setting is the weights-only form on raw observations
    given = RLADSAC("MlpPolicy", Bandit(), dataset=falls, device="cpu", actor_penalty=0.3, ent_coef="auto")
    assert (given.actor_penalty, given.ent_coef) == (0.3, "auto")
    paper = RLADSAC("MlpPolicy", Bandit(), dataset=falls, device="cpu", setting="paper")
    assert (paper.detector_name, paper.weight_fn, paper.actor_penalty, paper.ent_coef) == ("deep_svdd", None, 0.0, "auto")
    assert paper.detector_best_episodes == 1.0 and paper.dataset.transforms.obs_mean is None
    with pytest.raises(ValueError, match="setting must be one of recommended, paper, got 'best'"):
        RLADSAC("MlpPolicy", Bandit(), dataset=falls, device="cpu", setting="best")  # type: ignore[arg-type]


def test_train_writes_a_complete_run_and_evaluate_reads_it(conf: Path, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    logs = tmp_path / "logs"
    folder = train.main(train_args(conf, logs, "-params", "learning_rate:1e-3"))
    assert folder == logs / "rlad_sac" / f"{SLUG}_1"
    names = {path.name for path in folder.iterdir()}
    assert {f"{SLUG}.zip", f"{SLUG}.detector.pt", "config.yml", "args.yml", "command.txt", "evaluations.npz",
            "progress.csv", "best_model.zip", "best_model.detector.pt"} <= names  # fmt: skip
    assert not [name for name in names if name.startswith((".tmp", ".lock"))]
    config = yaml.safe_load((folder / "config.yml").read_text())
    expected = resolve_hyperparams("rlad_sac", PENDULUM_DATASET_ID, conf, {"learning_rate": 1e-3, "n_timesteps": 200})
    assert config == {**expected, "seed": 0}
    evaluations = np.load(folder / "evaluations.npz")
    np.testing.assert_array_equal(evaluations["timesteps"], [100, 200])

    assert train.main(train_args(conf, logs)) == logs / "rlad_sac" / f"{SLUG}_2"  # a new run id
    capsys.readouterr()
    mean_return, score = evaluate.main(["-f", str(logs), "--algo", "rlad_sac", "--env", PENDULUM_DATASET_ID, "--exp-id", "1",
                                        "-n", "2"])  # fmt: skip
    output = capsys.readouterr().out
    assert f"{SLUG}_1" in output and f"return {mean_return:.2f}" in output and f"normalized score {score:.2f}" in output
    assert np.isfinite(mean_return) and np.isfinite(score)


def test_tensorboard_events_go_into_the_run_folder(conf: Path, tmp_path: Path) -> None:
    pytest.importorskip("tensorboard")
    folder = train.main(train_args(conf, tmp_path, "-n", "100", "-tb"))
    assert list(folder.glob("events.out.tfevents*"))


@pytest.mark.parametrize(
    ("algo", "key", "value", "message"),
    [
        ("rlad_sac", "learning_rate", "lin_fast", r"'learning_rate' of rlad_sac must be a number or rl-zoo's linear"),
        ("rlad_sac", "learning_rate", "lin_-3e-4", r"linear schedule 'lin_<positive initial value>'.*got 'lin_-3e-4'"),
        ("rlad_sac", "learning_rate", "cos_3e-4", r"\(e.g. lin_3e-4\), got 'cos_3e-4'"),
        ("cql", "actor_learning_rate", "lin_3e-5", r"'actor_learning_rate' of cql must be a number.*only learning_rate"),
    ],
)
def test_learning_rate_strings_other_than_a_linear_schedule_are_refused(algo: str, key: str, value: str, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        resolve_hyperparams(algo, PENDULUM_DATASET_ID, overrides={key: value})


def test_a_linear_learning_rate_decays_to_zero_over_the_run_and_loads_safely(conf: Path, tmp_path: Path) -> None:
    """rl-zoo's ``lin_<initial value>``: the value at the first gradient step, 0 at the end of the run."""
    folder = train.main(train_args(conf, tmp_path, "--log-interval", "100", "-params", "learning_rate:lin_1e-3"))
    assert yaml.safe_load((folder / "config.yml").read_text())["learning_rate"] == "lin_1e-3"
    rates = pd.read_csv(folder / "progress.csv")["train/learning_rate"].dropna().to_numpy()
    # Logged at steps 100 and 200, each the rate of that step: 1e-3 x (1 - steps done before it / 200)
    np.testing.assert_allclose(rates, [1e-3 * 101 / 200, 1e-3 * 1 / 200])
    model = RLADSAC.load(folder / f"{SLUG}.zip", device="cpu")  # no pickle run
    assert model.lr_schedule(1.0) == pytest.approx(1e-3) and model.lr_schedule(0.25) == pytest.approx(2.5e-4)
    assert model.actor.optimizer.param_groups[0]["lr"] == pytest.approx(1e-3 / 200)


def test_cli_errors_are_clear(conf: Path, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    with pytest.raises(SystemExit):
        train.main(train_args(conf, tmp_path, "-params", "net_arch:[64]"))
    assert "Unknown hyperparameter 'net_arch' for rlad_sac" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        train.main(train_args(conf, tmp_path, "-params", "policy_kwargs:dict(net_arch=eval('[1]'))"))
    assert "is not allowed" in capsys.readouterr().err
    with pytest.raises(SystemExit):  # a value the constructor refuses: its message, no traceback, no run folder
        train.main(train_args(conf, tmp_path, "-params", "ent_coef:-1"))
    assert "error: rlad_sac: ent_coef must be a finite number >= 0" in capsys.readouterr().err
    assert not list_runs(tmp_path / "rlad_sac", SLUG) and not list_runs(tmp_path / "rlad_sac", SLUG, partial=True)


class Crash(RuntimeError):
    pass


def test_interrupted_run_resumes_from_its_last_checkpoint(conf: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    logs = tmp_path / "logs"
    args = train_args(conf, logs, "-n", "300", "--save-freq", "200")
    checkpoint_step = experiment.AtomicCheckpointCallback._on_step

    def crash_after_checkpoint(callback: experiment.AtomicCheckpointCallback) -> bool:
        checkpoint_step(callback)
        if callback.num_timesteps == 250:
            raise Crash
        return True

    monkeypatch.setattr(experiment.AtomicCheckpointCallback, "_on_step", crash_after_checkpoint)
    with pytest.raises(Crash):
        train.main(args)
    monkeypatch.setattr(experiment.AtomicCheckpointCallback, "_on_step", checkpoint_step)
    partial = logs / "rlad_sac" / f"{SLUG}_1.partial"
    assert not list_runs(logs / "rlad_sac", SLUG)  # nothing looks finished
    crashed = dict(np.load(partial / "evaluations.npz"))
    np.testing.assert_array_equal(crashed["timesteps"], [100, 200])

    folder = train.main(args)  # the same command again
    assert folder == logs / "rlad_sac" / f"{SLUG}_1" and not partial.exists()
    evaluations = np.load(folder / "evaluations.npz")
    np.testing.assert_array_equal(evaluations["timesteps"], [100, 200, 300])
    for key in ("results", "normalized_scores"):
        np.testing.assert_array_equal(evaluations[key][:2], crashed[key])
    rows = (folder / "progress.csv").read_text().splitlines()
    header = rows[0].split(",")
    steps = [int(float(row.split(",")[header.index("time/total_timesteps")])) for row in rows[1:]]
    assert steps == [100, 200, 300]
    assert sorted(path.name for path in folder.glob("rl_model_*_steps.zip")) == ["rl_model_200_steps.zip"]


def test_trained_agent_continues_in_a_new_run(conf: Path, tmp_path: Path) -> None:
    logs = tmp_path / "logs"
    first = train.main(train_args(conf, logs))
    second = train.main(["--algo", "rlad_sac", "--env", PENDULUM_DATASET_ID, "-n", "100", "--eval-freq", "100",
                         "--eval-episodes", "2", "-f", str(logs), "--seed", "1", "--verbose", "0",
                         "-i", str(first / f"{SLUG}.zip")])  # fmt: skip
    assert second.name == f"{SLUG}_2"
    evaluations = np.load(second / "evaluations.npz")
    np.testing.assert_array_equal(evaluations["timesteps"], [100, 200, 300])
    np.testing.assert_array_equal(evaluations["results"][:2], np.load(first / "evaluations.npz")["results"])
    config = yaml.safe_load((second / "config.yml").read_text())
    assert config["n_timesteps"] == 300 and config["policy_kwargs"] == {"net_arch": [32, 32]}
    assert config["dataset_kwargs"] == yaml.safe_load((first / "config.yml").read_text())["dataset_kwargs"] == {}


def test_detector_flags_are_refused_for_baselines() -> None:
    args = train.make_parser().parse_args(["--algo", "iql", "--env", PENDULUM_DATASET_ID, "--detector", "dagmm"])
    with pytest.raises(ConfigError, match=r"--detector and --detector-epochs apply to the RLAD algorithms only, not to iql"):
        experiment.run_hyperparams(args)
    hyperparams = resolve_hyperparams("iql", PENDULUM_DATASET_ID, None)
    assert not {"detector", "weight_fn", "w_max", "actor_penalty"} & set(hyperparams)


@pytest.mark.parametrize("algo", sorted(ALGOS))
def test_only_rlad_algorithms_carry_the_mixin(algo: str) -> None:
    """A baseline never inherits RLAD to switch it off: RLADMixin is in the MRO of the RLAD algorithms only."""
    is_rlad = algo.startswith("rlad_") or algo in ("spot", "sac_rnd")
    assert issubclass(ALGOS[algo], RLADMixin) == is_rlad
    assert is_rlad == any(base.__name__.startswith("RLAD") for base in ALGOS[algo].__mro__)


def test_a_run_from_before_an_argument_was_added_is_still_the_same_run(conf: Path, tmp_path: Path) -> None:
    hyperparams = {**resolve_hyperparams("rlad_sac", PENDULUM_DATASET_ID, conf), "seed": 0}
    folder = tmp_path / "rlad_sac" / f"{SLUG}_1"
    folder.mkdir(parents=True)
    # config.yml of a version without target_penalty_clip, whose default (10) keeps the earlier update
    assert hyperparams["target_penalty_clip"] == 10.0
    older = {key: value for key, value in hyperparams.items() if key != "target_penalty_clip"}
    save_yaml(folder / "config.yml", older)
    assert find_run(tmp_path / "rlad_sac", SLUG, hyperparams) == folder
    # ... but not once it is given another value, nor when a value the file has differs
    assert find_run(tmp_path / "rlad_sac", SLUG, {**hyperparams, "target_penalty_clip": 5.0}) is None
    assert find_run(tmp_path / "rlad_sac", SLUG, {**hyperparams, "tau": 0.01}) is None
    # A key the file lacks that is not at its default is a different run
    save_yaml(folder / "config.yml", {key: value for key, value in hyperparams.items() if key != "batch_size"})
    assert hyperparams["batch_size"] != 256
    assert find_run(tmp_path / "rlad_sac", SLUG, hyperparams) is None
