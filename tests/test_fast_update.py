import copy
from pathlib import Path
from typing import Any

import pytest
import torch as th

from sb3_rlad import OfflineReplayBuffer
from sb3_rlad.bc import BC, GaussianBC
from sb3_rlad.bear import BEAR
from sb3_rlad.common import fast_step, offline
from sb3_rlad.common.distributions import actor_log_prob
from sb3_rlad.common.fast_step import FunctionalAdam, adam_tensors, adam_update
from sb3_rlad.cql import CQL
from sb3_rlad.datasets import PENDULUM_DATASET_ID, make_pendulum_dataset
from sb3_rlad.detectors import DeepSVDD
from sb3_rlad.iql import IQL
from sb3_rlad.rebrac import ReBRAC
from sb3_rlad.rlad_bear import RLADBEAR
from sb3_rlad.rlad_cql import RLADCQL
from sb3_rlad.rlad_crossq import RLADCrossQ
from sb3_rlad.rlad_sac import RLADSAC
from sb3_rlad.rlad_td3 import RLADTD3
from sb3_rlad.rlad_tqc import RLADTQC
from sb3_rlad.sac import OfflineSAC
from sb3_rlad.td3 import OfflineTD3
from sb3_rlad.td3_bc import TD3BC

from helpers import DETECTOR_FIT, SMALL_SVDD, Bandit, bandit_dataset, make, small_net


@pytest.fixture(autouse=True)
def traced_only(monkeypatch: pytest.MonkeyPatch) -> None:
    """Compile with "aot_eager": dynamo's one graph with its traced backward, without inductor's code generation
    and C++ build (about a minute on a loaded 2-core machine, per graph)."""
    monkeypatch.setattr(fast_step, "COMPILE_BACKEND", "aot_eager")


@pytest.fixture
def pendulum() -> OfflineReplayBuffer:
    make_pendulum_dataset(n_steps=1000, seed=0)
    return OfflineReplayBuffer.from_minari(PENDULUM_DATASET_ID, device="cpu")


@pytest.fixture
def svdd(pendulum: OfflineReplayBuffer) -> DeepSVDD:
    return DeepSVDD(**SMALL_SVDD).fit(pendulum, seed=0, device="cpu", **DETECTOR_FIT)


def make_rlad(buffer: OfflineReplayBuffer, **kwargs: Any) -> RLADSAC:
    kwargs.setdefault("setting", "paper")
    return RLADSAC("MlpPolicy", dataset=buffer, batch_size=64, seed=0, device="cpu", policy_kwargs=small_net(), **kwargs)


def trained(model: RLADSAC, n_steps: int, seed: int) -> dict[str, th.Tensor]:
    """Train with the global random stream seeded; return the policy's and the optimizers' tensors."""
    th.manual_seed(seed)
    model.learn(n_steps, reset_num_timesteps=False)
    tensors = {f"policy.{name}": value.clone() for name, value in model.policy.state_dict().items()}
    for name, optimizer in zip(["actor", "critic", "ent_coef"], model._optimizers(), strict=True):
        for i, state in optimizer.state_dict()["state"].items():
            tensors |= {f"{name}.{i}.{key}": value.clone() for key, value in state.items()}
    return tensors


def assert_all_close(ours: dict[str, th.Tensor], theirs: dict[str, th.Tensor]) -> None:
    assert ours.keys() == theirs.keys()
    for name, value in ours.items():
        th.testing.assert_close(value, theirs[name], msg=name)


def test_adam_update_is_torch_adam() -> None:
    th.manual_seed(0)
    ours, theirs = th.randn(5, 3), th.randn(4)
    reference = [ours.clone().requires_grad_(), theirs.clone().requires_grad_()]
    optimizer = th.optim.Adam(reference, lr=0.01, betas=(0.8, 0.9), weight_decay=0.1)
    functional = th.optim.Adam([ours, theirs], lr=0.01, betas=(0.8, 0.9), weight_decay=0.1)
    tensors = adam_tensors(functional)
    for _ in range(3):
        grads = [th.randn(5, 3), th.randn(4)]
        for param, grad in zip(reference, grads, strict=True):
            param.grad = grad
        optimizer.step()
        adam_update(tensors, grads)
    for param, expected in zip([ours, theirs], reference, strict=True):
        th.testing.assert_close(param, expected.detach())
    # The state is the optimizer's own: its eager step() continues from the functional steps.
    assert float(functional.state[ours]["step"]) == 3
    th.testing.assert_close(functional.state[ours]["exp_avg_sq"], optimizer.state[reference[0]]["exp_avg_sq"])


def test_descend_is_fused_adam_step_bit_for_bit() -> None:
    th.manual_seed(0)
    networks = [th.nn.Sequential(th.nn.Linear(3, 8), th.nn.ReLU(), th.nn.Linear(8, 1)) for _ in range(2)]
    networks[1].load_state_dict(networks[0].state_dict())
    reference, functional = (th.optim.Adam(network.parameters(), lr=0.01, fused=True) for network in networks)
    descender = FunctionalAdam(functional)
    for step in range(4):
        if step == 2:
            # New state tensors (equal values): the descender must follow them
            functional.load_state_dict(copy.deepcopy(reference.state_dict()))
        inputs = th.randn(16, 3)
        reference.zero_grad()
        networks[0](inputs).square().mean().backward()
        reference.step()
        descender.descend(networks[1](inputs).square().mean())
    for ours, theirs in zip(networks[1].parameters(), networks[0].parameters(), strict=True):
        th.testing.assert_close(ours, theirs, rtol=0, atol=0)
        assert ours.grad is None
        assert float(functional.state[ours]["step"]) == 4


def test_adam_tensors_refuse_other_optimizers() -> None:
    param = th.zeros(2, requires_grad=True)
    with pytest.raises(ValueError, match=r"must be a torch\.optim\.Adam .* no options: it is a SGD"):
        adam_tensors(th.optim.SGD([param], lr=0.1))
    with pytest.raises(ValueError, match="no options: it uses amsgrad"):
        adam_tensors(th.optim.Adam([param], amsgrad=True))


@pytest.mark.parametrize("use_sde", [False, True])
def test_several_actions_per_observation_are_those_of_the_repeated_observations(
    pendulum: OfflineReplayBuffer, use_sde: bool
) -> None:
    """CQL's and BEAR's sampled actions: the actor runs once per observation, the samples are those of the repeats."""
    model = OfflineSAC("MlpPolicy", dataset=pendulum, seed=0, device="cpu", policy_kwargs=small_net(), use_sde=use_sde)
    observations = pendulum.sample(5).observations
    noise = th.randn(15, 1)
    th.manual_seed(0)
    actions, log_prob = actor_log_prob(model.actor, observations, None if use_sde else noise, n_samples=3)
    th.manual_seed(0)
    expected = actor_log_prob(model.actor, observations.repeat_interleave(3, 0), None if use_sde else noise)
    assert actions.shape == (15, 1) and log_prob.shape == (15, 1)
    th.testing.assert_close((actions, log_prob), expected)
    # Each copy of an observation has its own draw (gSDE's noise is a function of the observation: equal copies)
    assert th.allclose(actions[0], actions[1]) == use_sde


def test_compiled_update_is_the_eager_update_saved_and_loaded(
    pendulum: OfflineReplayBuffer, svdd: DeepSVDD, tmp_path: Path
) -> None:
    eager = make_rlad(pendulum, detector=svdd)
    compiled = make_rlad(pendulum, detector=svdd, compile_update=True)
    assert_all_close(trained(compiled, 4, seed=1), trained(eager, 4, seed=1))
    # The same losses, Q-values and detector weights were logged; the weights are far from 1, so the parameters
    # would differ had the compiled graph not applied them.
    statistics = compiled.update_statistics()
    assert statistics == pytest.approx(eager.update_statistics(), rel=1e-4)
    assert statistics["rlad/weight_min"] < 0.9

    compiled.save(tmp_path / "model.zip")
    loaded = RLADSAC.load(tmp_path / "model.zip", dataset=pendulum, device="cpu")
    assert loaded.compile_update
    assert_all_close(trained(loaded, 3, seed=2), trained(eager, 3, seed=2))


def test_compiled_update_scores_with_residual_atanh_detectors(pendulum: OfflineReplayBuffer) -> None:
    """The action model and the atanh inside the compiled graph: the same update as the eager one."""
    detector = DeepSVDD(**SMALL_SVDD, action_features="residual", atanh_actions=True)
    detector.fit(pendulum, seed=0, device="cpu", **DETECTOR_FIT)
    eager = make_rlad(pendulum, detector=detector)
    compiled = make_rlad(pendulum, detector=detector, compile_update=True)
    assert_all_close(trained(compiled, 3, seed=1), trained(eager, 3, seed=1))
    assert compiled.update_statistics()["rlad/weight_min"] < 0.9


def test_compiled_update_refuses_gsde(pendulum: OfflineReplayBuffer) -> None:
    with pytest.raises(ValueError, match=r"compile_update=True does not support gSDE \(use_sde=True\)"):
        make_rlad(pendulum, weight_fn="none", use_sde=True, compile_update=True)


def test_auto_compiles_long_runs_only(pendulum: OfflineReplayBuffer, svdd: DeepSVDD, monkeypatch: pytest.MonkeyPatch) -> None:
    short = make_rlad(pendulum, detector=svdd)
    assert short.compile_update == "auto"
    short.learn(3)
    assert short._compiled_update is None  # a short run steps eagerly
    monkeypatch.setattr(offline, "COMPILE_MIN_STEPS", 4)
    eager = make_rlad(pendulum, detector=svdd, compile_update=False)
    auto = make_rlad(pendulum, detector=svdd)
    assert_all_close(trained(auto, 4, seed=1), trained(eager, 4, seed=1))
    assert auto._compiled_update is not None
    # A non-Adam optimizer: "auto" steps eagerly, True is refused with the reason
    sgd = {"optimizer_class": th.optim.SGD, **small_net()}
    model = RLADSAC("MlpPolicy", dataset=pendulum, detector=svdd, seed=0, device="cpu", policy_kwargs=sgd)
    model.learn(4)
    assert model._compiled_update is None
    with pytest.raises(ValueError, match="the optimizers must be plain Adam, but it is a SGD"):
        RLADSAC("MlpPolicy", dataset=pendulum, detector=svdd, device="cpu", policy_kwargs=sgd, compile_update=True)


# CQL's two graphs (behaviour-cloning warm start, then SAC's actor loss) and its eager Lagrange step after them
CQL_SETTINGS = {"bc_steps": 2, "lagrange_threshold": 1.0, "cql_n_actions": 3}
# BEAR's two graphs (the MMD-only warm start, then the whole actor loss), with a learned entropy coefficient
BEAR_SETTINGS = {"warmup_steps": 2, "ent_coef": "auto", "n_target_samples": 3, "n_mmd_samples": 2}


@pytest.mark.parametrize(
    "algo", [RLADTD3, TD3BC, ReBRAC, RLADTQC, RLADCrossQ, RLADCQL, RLADBEAR, BC, GaussianBC, IQL, CQL, BEAR]
)
def test_compiled_update_of_other_hosts_is_the_eager_update(pendulum: OfflineReplayBuffer, svdd: DeepSVDD, algo: type) -> None:
    """TD3's and CrossQ's two graphs (with and without the delayed actor update), TQC's, CQL's and the baselines'
    against the eager step."""
    rlad = algo in (RLADTD3, RLADTQC, RLADCrossQ, RLADCQL, RLADBEAR)
    kwargs: dict[str, Any] = {"detector": svdd, "actor_penalty": 0.5, "target_penalty": 0.5} if rlad else {}
    if issubclass(algo, CQL):
        kwargs.update(CQL_SETTINGS)
    if issubclass(algo, BEAR):
        kwargs.update(BEAR_SETTINGS)
    if algo is ReBRAC:
        kwargs.update(actor_beta=0.2, critic_beta=0.5)
    if algo is RLADCrossQ:
        kwargs["policy_delay"] = 2  # two actor updates in 5 steps: the second one past the batch renorm's warm-up
    extra: dict[type, dict[str, Any]] = {RLADTQC: {"n_quantiles": 5}, RLADCrossQ: {"renorm_warmup_steps": 0}}
    net = small_net(**extra.get(algo, {}))
    settings = {"batch_size": 64, "seed": 0, "device": "cpu", "policy_kwargs": net, **kwargs}
    eager = algo("MlpPolicy", dataset=pendulum, compile_update=False, **settings)
    compiled = algo("MlpPolicy", dataset=pendulum, compile_update=True, **settings)
    for model in (eager, compiled):
        th.manual_seed(1)
        model.learn(5)
    for (name, ours), theirs in zip(compiled.policy.state_dict().items(), eager.policy.state_dict().values(), strict=True):
        th.testing.assert_close(ours, theirs, msg=name)
    if issubclass(algo, CQL):
        assert compiled.log_alpha_prime != 1.0  # the Lagrange steps ran
        th.testing.assert_close(compiled.log_alpha_prime, eager.log_alpha_prime)
    if issubclass(algo, BEAR):
        assert compiled.log_lagrange != 0.0  # the Lagrange steps ran
        th.testing.assert_close(compiled.log_lagrange, eager.log_lagrange)
        th.testing.assert_close(compiled.log_ent_coef, eager.log_ent_coef)


@pytest.mark.parametrize("online_scale", [0.0, 0.5])
def test_compiled_fine_tuning_that_scales_down_the_online_rows_is_the_eager_one(online_scale: float) -> None:
    """The rows' penalty shares enter the compiled graph as one tensor (the scored rows as a constant when the online
    ones are spared): the same steps as the eager update, all rows offline and the dataset's half online."""
    density = {"hidden_sizes": (8,), "n_components": 2}
    settings: dict[str, Any] = {"detector": "action_density", "detector_kwargs": density, "detector_fit_kwargs": {"epochs": 2},
                "weight_fn": "none", "actor_penalty": 0.5, "target_penalty": 0.5, "batch_size": 32}  # fmt: skip
    policies = []
    for compiled in (False, True):
        model = make(RLADSAC, bandit_dataset(noise=0.5, n=200), compile_update=compiled, **settings)
        th.manual_seed(1)
        model.learn(4)
        model.finetune(4, online_penalty_scale=online_scale)
        assert model._row_penalty_key == (32, 16, online_scale)
        policies.append(model.policy.state_dict())
    eager, compiled_policy = policies
    for name, value in compiled_policy.items():
        th.testing.assert_close(value, eager[name], msg=name)


def test_many_compiled_settings_in_one_process(pendulum: OfflineReplayBuffer, monkeypatch: pytest.MonkeyPatch) -> None:
    """Each setting that changes the update's code path (here a learned or a fixed entropy coefficient) gets its own
    graph of the one update function: dynamo's per-function limit (8 by default, here 1 so that two settings show
    it) must not stop a sweep or a benchmark that compiles many settings in one process."""
    monkeypatch.setattr(th._dynamo.config, "recompile_limit", 1)
    for ent_coef in ("auto", 0.1):
        model = OfflineSAC("MlpPolicy", dataset=pendulum, batch_size=64, seed=0, device="cpu", policy_kwargs=small_net(),
                           ent_coef=ent_coef, compile_update=True)  # fmt: skip
        before = [param.clone() for param in model.policy.parameters()]
        model.learn(2)
        assert all(not th.equal(a, b) for a, b in zip(before, model.policy.parameters(), strict=True))


class EagerOnlyTD3(OfflineTD3):
    compilable = False


def test_algorithms_without_a_compiled_update_refuse_it() -> None:
    dataset = bandit_dataset(noise=0.5, n=100)
    with pytest.raises(ValueError, match="EagerOnlyTD3 has no compiled update: compile_update must be False or 'auto'"):
        EagerOnlyTD3("MlpPolicy", Bandit(), dataset=dataset, device="cpu", compile_update=True)
    with pytest.raises(ValueError, match="compile_update must be True, False or 'auto', got 'yes'"):
        BEAR("MlpPolicy", Bandit(), dataset=dataset, device="cpu", compile_update="yes")
