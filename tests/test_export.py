"""export_policy and python -m sb3_rlad.export: the exported graphs act on the raw environment as predict() does."""

import re
import shutil
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import onnxruntime as ort
import pytest
import torch as th
from stable_baselines3 import PPO, SAC
from stable_baselines3.common.preprocessing import get_action_dim

from sb3_rlad import BEAR, OfflineReplayBuffer, export_policy, train
from sb3_rlad.datasets import PENDULUM_DATASET_ID, make_pendulum_dataset
from sb3_rlad.export.__main__ import main
from sb3_rlad.rlad import RLADMixin
from sb3_rlad.zoo.algos import ALGOS

from helpers import SMALL_SVDD, Bandit, small_net

# PyTorch deprecates TorchScript, the format asked for
pytestmark = pytest.mark.filterwarnings(r"ignore:`torch\.jit\.\w+` is deprecated:DeprecationWarning")
# Every algorithm class of the command lines, by name
CLASSES = {algorithm.__name__: algorithm for algorithm in ALGOS.values()}
# The raw dataset states the graphs are compared on
N_STATES = 1000
# torch.jit.load in a process that never imports sb3_rlad: the actions of each graph on its inputs
TORCHSCRIPT_RUNNER = """
import sys
import numpy as np
import torch as th

th.set_num_threads(1)
folder = sys.argv[1]
for name in sys.argv[2:]:
    inputs = np.load(f"{folder}/{name}.inputs.npz")
    graph = th.jit.load(f"{folder}/{name}.pt")
    np.save(f"{folder}/{name}.actions.npy", graph(*(th.as_tensor(inputs[key]) for key in inputs.files)).numpy())
assert not {"sb3_rlad", "stable_baselines3"} & set(sys.modules)
"""


@pytest.fixture(scope="module")
def module_minari_root(tmp_path_factory: pytest.TempPathFactory) -> Iterator[pytest.MonkeyPatch]:
    """A Minari root with the Pendulum dataset, shared by the module's fixtures."""
    with pytest.MonkeyPatch.context() as monkeypatch:
        monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path_factory.mktemp("minari_datasets")))
        make_pendulum_dataset(n_steps=2000, seed=0)
        yield monkeypatch


@pytest.fixture(scope="module")
def pendulum(module_minari_root: pytest.MonkeyPatch) -> OfflineReplayBuffer:
    return OfflineReplayBuffer.from_minari(PENDULUM_DATASET_ID, "cpu", normalize_observations=True)


@pytest.fixture(scope="module")
def states(module_minari_root: pytest.MonkeyPatch) -> np.ndarray:
    return OfflineReplayBuffer.from_minari(PENDULUM_DATASET_ID, "cpu").observations[:N_STATES].numpy()


def quick_model(algorithm: type, dataset: OfflineReplayBuffer) -> Any:
    kwargs: dict[str, Any] = {"batch_size": 64, "seed": 0, "device": "cpu", "policy_kwargs": small_net()}
    if issubclass(algorithm, BEAR):
        kwargs.update(warmup_steps=5, n_target_samples=2, policy_kwargs=small_net(vae_net_arch=[32]))
    if issubclass(algorithm, RLADMixin):
        kwargs.update(detector="deep_svdd", detector_kwargs=SMALL_SVDD, detector_fit_kwargs={"epochs": 1})
    return algorithm("MlpPolicy", dataset=dataset, **kwargs).learn(20)


@pytest.fixture(scope="module")
def models(pendulum: OfflineReplayBuffer) -> dict[str, Any]:
    return {name: quick_model(algorithm, pendulum) for name, algorithm in CLASSES.items()}


@pytest.fixture(scope="module")
def exported(models: dict[str, Any], tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A folder with each model's graphs, ``<name>.onnx`` and ``<name>.pt``."""
    folder = tmp_path_factory.mktemp("exported")
    for name, model in models.items():
        assert export_policy(model, folder / f"{name}.onnx") == folder / f"{name}.onnx"
        export_policy(model, folder / f"{name}.pt", format="torchscript")
    return folder


def graph_inputs(model: Any, observations: np.ndarray, seed: int) -> dict[str, np.ndarray]:
    """:return: The graph's inputs: the observations, and for BEAR the draws predict() makes after manual_seed(seed)"""
    inputs = {"observation": observations}
    if isinstance(model, BEAR):
        th.manual_seed(seed)
        inputs["noise"] = th.randn(len(observations), model.policy.n_eval_samples, get_action_dim(model.action_space)).numpy()
    return inputs


def predicted(model: Any, observations: np.ndarray, seed: int) -> np.ndarray:
    th.manual_seed(seed)  # BEAR's deterministic action is the best of sampled ones
    return model.predict(observations, deterministic=True)[0]


@pytest.mark.parametrize("name", CLASSES)
def test_the_onnx_graph_acts_as_predict_on_raw_observations(name: str, models: dict[str, Any], exported: Path,
                                                             states: np.ndarray) -> None:  # fmt: skip
    model = models[name]
    session = ort.InferenceSession(exported / f"{name}.onnx", providers=["CPUExecutionProvider"])
    inputs = graph_inputs(model, states, seed=0)
    assert [node.name for node in session.get_inputs()] == list(inputs)
    assert [node.name for node in session.get_outputs()] == ["action"]
    (actions,) = session.run(None, inputs)
    np.testing.assert_allclose(actions, predicted(model, states, seed=0), rtol=0, atol=1e-5)


@pytest.fixture(scope="module")
def torchscript_actions(models: dict[str, Any], exported: Path, states: np.ndarray) -> dict[str, np.ndarray]:
    """The actions of every TorchScript graph on the states, computed in a fresh process."""
    for name, model in models.items():
        np.savez(exported / f"{name}.inputs.npz", *graph_inputs(model, states, seed=1).values())
    subprocess.run([sys.executable, "-c", TORCHSCRIPT_RUNNER, str(exported), *models], check=True, timeout=120)
    return {name: np.load(exported / f"{name}.actions.npy") for name in models}


@pytest.mark.parametrize("name", CLASSES)
def test_the_torchscript_graph_acts_as_predict_in_a_fresh_process(
    name: str, models: dict[str, Any], torchscript_actions: dict[str, np.ndarray], states: np.ndarray
) -> None:
    np.testing.assert_allclose(torchscript_actions[name], predicted(models[name], states, seed=1), rtol=0, atol=1e-5)


def episode_return(env: gym.Env, act: Any, seed: int) -> float:
    """:return: The return of one episode where ``act(observation, step)`` chooses the actions"""
    observation, _ = env.reset(seed=seed)
    total, done, step = 0.0, False, 0
    while not done:
        observation, reward, terminated, truncated, _ = env.step(act(observation, step))
        total, done, step = total + float(reward), terminated or truncated, step + 1
    return total


@pytest.mark.parametrize("name", CLASSES)
def test_an_episode_driven_by_the_onnx_graph_returns_as_predict(name: str, models: dict[str, Any], exported: Path) -> None:
    model = models[name]
    session = ort.InferenceSession(exported / f"{name}.onnx", providers=["CPUExecutionProvider"])

    def exported_action(observation: np.ndarray, step: int) -> np.ndarray:
        return session.run(None, graph_inputs(model, observation[None], seed=step))[0][0]

    def predicted_action(observation: np.ndarray, step: int) -> np.ndarray:
        return predicted(model, observation, seed=step)

    env = gym.make("Pendulum-v1", max_episode_steps=50)
    assert episode_return(env, exported_action, seed=3) == pytest.approx(episode_return(env, predicted_action, seed=3))


def test_sb3_models_export_with_their_unscaling_or_clipping(tmp_path: Path, states: np.ndarray) -> None:
    """SAC squashes its actions (unscaled to [-2, 2]); PPO's Gaussian mean, pushed beyond [-1, 1], is clipped."""
    sac = SAC("MlpPolicy", "Pendulum-v1", device="cpu", seed=0, policy_kwargs={"net_arch": [8]})
    ppo = PPO("MlpPolicy", Bandit(), device="cpu", seed=0, policy_kwargs={"net_arch": [8]})
    assert isinstance(ppo.policy.action_net, th.nn.Linear)
    th.nn.init.constant_(ppo.policy.action_net.bias, 3.0)
    for model, observations in ((sac, states), (ppo, states[:, :2])):
        path = export_policy(model, tmp_path / "policy.onnx")
        (actions,) = ort.InferenceSession(path, providers=["CPUExecutionProvider"]).run(None, {"observation": observations})
        np.testing.assert_allclose(actions, model.predict(observations, deterministic=True)[0], rtol=0, atol=1e-5)
    assert np.all(actions == 1.0)


def test_export_refuses_an_unknown_format_and_a_model_without_a_policy(models: dict[str, Any], tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="must be one of onnx, torchscript, got 'tflite'"):
        export_policy(models["TD3BC"], tmp_path / "policy.tflite", format="tflite")
    with pytest.raises(ValueError, match="A Bandit has no SB3 policy to export"):
        export_policy(Bandit(), tmp_path / "policy.onnx")  # type: ignore[arg-type]
    assert not list(tmp_path.iterdir())


@pytest.fixture(scope="module")
def logs(module_minari_root: pytest.MonkeyPatch, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A log folder with one finished td3_bc run of 20 gradient steps on the Pendulum dataset."""
    folder = tmp_path_factory.mktemp("logs")
    train.main(["--algo", "td3_bc", "--env", PENDULUM_DATASET_ID, "-n", "20", "--eval-freq", "0", "-f", str(folder),
                "--seed", "0", "--verbose", "0", "-params", "batch_size:64",
                "policy_kwargs:dict(net_arch=[32, 32])"])  # fmt: skip
    return folder


def test_the_cli_exports_a_run_folders_model(logs: Path, tmp_path: Path, states: np.ndarray,
                                             capsys: pytest.CaptureFixture) -> None:  # fmt: skip
    run = ["-f", str(logs), "--algo", "td3_bc", "--env", PENDULUM_DATASET_ID]
    onnx_path = main([*run, "--format", "onnx", "-o", str(tmp_path / "policy.onnx")])
    torchscript_path = main([*run, "--exp-id", "1", "--format", "torchscript", "-o", str(tmp_path / "policy.pt")])
    (zip_path,) = (logs / "td3_bc").glob("*/*.zip")
    assert capsys.readouterr().out.splitlines()[0] == (
        f"Exported the deterministic policy of {zip_path} to {onnx_path} (onnx)"
    )
    model = ALGOS["td3_bc"].load(zip_path, device="cpu")
    expected = model.predict(states, deterministic=True)[0]
    (actions,) = ort.InferenceSession(onnx_path, providers=["CPUExecutionProvider"]).run(None, {"observation": states})
    np.testing.assert_allclose(actions, expected, rtol=0, atol=1e-5)
    graph: Any = th.jit.load(torchscript_path)
    np.testing.assert_allclose(graph(th.as_tensor(states)).numpy(), expected, rtol=0, atol=1e-5)


@pytest.mark.parametrize("problem", ["format", "folder", "run", "other_algo", "output", "onnx_missing"])
def test_the_cli_refuses_bad_input_in_one_line(problem: str, logs: Path, tmp_path: Path, capsys: pytest.CaptureFixture,
                                               monkeypatch: pytest.MonkeyPatch) -> None:  # fmt: skip
    output = tmp_path / "policy.onnx"
    args = {"-f": str(logs), "--algo": "td3_bc", "--env": PENDULUM_DATASET_ID, "--format": "onnx", "-o": str(output)}
    expected = {
        "format": "--format: The export format must be one of onnx, torchscript, got 'tflite'",
        "folder": f"No finished run of td3_bc on {PENDULUM_DATASET_ID} in {tmp_path / 'nowhere' / 'td3_bc'}",
        "run": "The run folder .*_7 was not found \\(latest run id: 1\\)",
        "other_algo": "TD3BC.*\\(on the command line: --algo td3_bc\\)",
        "output": f"-o/--output {tmp_path} is a folder, not a file to write",
        "onnx_missing": "--format: The onnx format needs the onnx package: pip install sb3-rlad\\[export\\]",
    }[problem]
    if problem == "format":
        args["--format"] = "tflite"
    elif problem == "folder":
        args["-f"] = str(tmp_path / "nowhere")
    elif problem == "run":
        args["--exp-id"] = "7"
    elif problem == "other_algo":
        shutil.copytree(logs / "td3_bc", tmp_path / "logs" / "td3")
        args.update({"-f": str(tmp_path / "logs"), "--algo": "td3"})
    elif problem == "output":
        args["-o"] = str(tmp_path)
    else:
        monkeypatch.setitem(sys.modules, "onnx", None)
    with pytest.raises(SystemExit) as exit_status:
        main([item for pair in args.items() for item in pair])
    assert exit_status.value.code == 2
    message = capsys.readouterr().err
    assert message.count("\n") == 1 and message.startswith("python -m sb3_rlad.export: error: ")
    assert re.search(expected, message), message
    assert not output.exists()


def test_export_help_answers_without_importing_torch() -> None:
    code = (
        "import contextlib, io, sys\n"
        "from sb3_rlad.export.__main__ import main\n"
        "with contextlib.suppress(SystemExit), contextlib.redirect_stdout(io.StringIO()):\n"
        "    main(['--help'])\n"
        "print(sorted({name.split('.')[0] for name in sys.modules} & {'torch', 'stable_baselines3', 'onnx'}))\n"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert result.stdout.strip() == "[]"
