"""A trained model's deterministic policy as a standalone graph: raw observations in, actions in the env's units out."""

import os
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import ClassVar

import torch as th
from gymnasium import spaces
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.policies import BasePolicy
from torch import nn

from sb3_rlad.bear.policies import BEARPolicy
from sb3_rlad.common.files import atomic_path
from sb3_rlad.common.offline import OfflineAlgorithm
from sb3_rlad.common.offline_buffer import DatasetTransforms
from sb3_rlad.export.formats import check_format

# The opset of SB3's ONNX export recipe
ONNX_OPSET = 17


class PolicyGraph(nn.Module):
    """
    The deterministic action of a policy on the environment's raw observations, computed as
    ``model.predict(observation, deterministic=True)`` computes it: the model's observation standardization, the
    policy, then SB3's post-processing of a Box action (a squashed action is unscaled from [-1, 1] to the action
    space's bounds, another one is clipped to them).

    :param policy: The trained policy (Box observation and action spaces)
    :param transforms: The observation transforms the model was trained with
    """

    # The names of the graph's inputs, those of forward()
    input_names: ClassVar[tuple[str, ...]] = ("observation",)
    obs_mean: th.Tensor
    obs_std: th.Tensor
    low: th.Tensor
    high: th.Tensor

    def __init__(self, policy: BasePolicy, transforms: DatasetTransforms):
        super().__init__()
        observation_space, action_space = policy.observation_space, policy.action_space
        if not isinstance(observation_space, spaces.Box) or not isinstance(action_space, spaces.Box):
            raise ValueError(f"Only a policy of Box spaces exports, not one of {observation_space} and {action_space}")
        self.policy = policy
        self.squash_output = policy.squash_output
        # Without standardization, (x - 0) / 1 is x exactly
        obs_mean = th.zeros(observation_space.shape) if transforms.obs_mean is None else th.as_tensor(transforms.obs_mean)
        obs_std = th.ones(observation_space.shape) if transforms.obs_std is None else th.as_tensor(transforms.obs_std)
        self.register_buffer("obs_mean", obs_mean.to(policy.device))
        self.register_buffer("obs_std", obs_std.to(policy.device))
        self.register_buffer("low", th.as_tensor(action_space.low, dtype=th.float32, device=policy.device))
        self.register_buffer("high", th.as_tensor(action_space.high, dtype=th.float32, device=policy.device))

    def example_inputs(self, batch_size: int = 2) -> tuple[th.Tensor, ...]:
        """
        :param batch_size: Number of observations
        :return: Inputs of :meth:`forward` to trace the graph with
        """
        return (th.zeros((batch_size, *self.obs_mean.shape), device=self.obs_mean.device),)

    def standardize(self, observation: th.Tensor) -> th.Tensor:
        """
        :param observation: Raw observations, shape (batch, *obs_shape)
        :return: The observations the policy was trained on
        """
        return (observation - self.obs_mean) / self.obs_std

    def to_env_units(self, action: th.Tensor) -> th.Tensor:
        """
        :param action: The policy's actions, shape (batch, action_dim)
        :return: The actions in the action space's units, as SB3's ``predict()`` returns them
        """
        if self.squash_output:
            return self.low + (0.5 * (action + 1.0) * (self.high - self.low))
        return th.clamp(action, self.low, self.high)

    def forward(self, observation: th.Tensor) -> th.Tensor:
        """
        :param observation: Raw observations, shape (batch, *obs_shape), in float32
        :return: The deterministic actions, shape (batch, action_dim)
        """
        return self.to_env_units(self.policy._predict(self.standardize(observation), deterministic=True))


class BEARPolicyGraph(PolicyGraph):
    """
    BEAR's deterministic action, the one of ``n_eval_samples`` actions of the policy with the largest Q_1
    (:class:`~sb3_rlad.bear.BEARPolicy`), with the samples' standard normal draws as an input: the graph is a
    function of its inputs, and ``noise`` drawn as ``torch.randn`` draws it reproduces ``predict()``.

    :param policy: The trained BEAR policy
    :param transforms: The observation transforms the model was trained with
    """

    input_names = ("observation", "noise")
    policy: BEARPolicy

    def example_inputs(self, batch_size: int = 2) -> tuple[th.Tensor, ...]:
        noise = th.zeros((batch_size, self.policy.n_eval_samples, *self.low.shape), device=self.low.device)
        return (*super().example_inputs(batch_size), noise)

    def forward(self, observation: th.Tensor, noise: th.Tensor) -> th.Tensor:  # type: ignore[override]
        """
        :param observation: Raw observations, shape (batch, *obs_shape), in float32
        :param noise: Standard normal draws of the sampled actions, shape (batch, n_eval_samples, action_dim)
        :return: The deterministic actions, shape (batch, action_dim)
        """
        n_samples, action_dim = self.policy.n_eval_samples, self.low.shape[0]
        repeated = self.standardize(observation).repeat_interleave(n_samples, dim=0)
        mean, log_std, _ = self.policy.actor.get_action_dist_params(repeated)
        actions = th.tanh(mean + noise.flatten(0, 1) * log_std.exp())
        q_values = self.policy.critic.q1_forward(repeated, actions).view(-1, n_samples)
        best = q_values.argmax(dim=1).view(-1, 1, 1).expand(-1, 1, action_dim)
        return self.to_env_units(actions.view(-1, n_samples, action_dim).gather(1, best).squeeze(1))


def policy_graph(model: BaseAlgorithm) -> PolicyGraph:
    """
    :param model: A trained model
    :return: Its deterministic policy as a module, in evaluation mode
    :raise ValueError: For a model without an SB3 policy
    """
    policy = getattr(model, "policy", None)
    if not isinstance(policy, BasePolicy):
        raise ValueError(f"A {type(model).__name__} has no SB3 policy to export")
    transforms = model.observation_transforms if isinstance(model, OfflineAlgorithm) else DatasetTransforms()
    graph_class = BEARPolicyGraph if isinstance(policy, BEARPolicy) else PolicyGraph
    return graph_class(policy, transforms).eval()


def export_policy(
    model: BaseAlgorithm, path: str | os.PathLike, format: str = "onnx", opset_version: int = ONNX_OPSET
) -> Path:
    """
    Write the deterministic policy of a trained model as a standalone graph: its input ``observation`` is a batch
    of the environment's raw observations (float32, the batch dimension dynamic), its output ``action`` the batch's
    actions in the environment's units, equal to ``model.predict(observation, deterministic=True)``'s. The model's
    observation standardization and SB3's unscaling (or clipping) of the actions are part of the graph. A BEAR
    policy's graph has a second input, ``noise``: standard normal draws of shape
    ``(batch, n_eval_samples, action_dim)``, from which it samples the actions it picks the best of.

    :param model: A trained model
    :param path: The file to write (its folder is created if needed)
    :param format: ``"onnx"`` (run with onnxruntime; needs the ``onnx`` package) or ``"torchscript"`` (load with
        ``torch.jit.load``)
    :param opset_version: The ONNX opset of an ``"onnx"`` export
    :return: The path written
    :raise ValueError: For an unknown format, or a model without an SB3 policy
    :raise ImportError: For ``"onnx"`` without the ``onnx`` package
    """
    check_format(format)
    graph = policy_graph(model)
    path = Path(path)
    with atomic_path(path) as partial, th.no_grad(), _tracing_warnings_ignored():
        if format == "onnx":
            _write_onnx(graph, partial, opset_version)
        else:
            th.jit.save(th.jit.freeze(th.jit.trace(graph, graph.example_inputs())), str(partial))
    return path


@contextmanager
def _tracing_warnings_ignored() -> Iterator[None]:
    """Ignore what tracing an SB3 policy warns about that does not concern the graph it records."""
    with warnings.catch_warnings():
        # A Gaussian distribution checks its arguments in Python: a check, not part of the action computed
        warnings.filterwarnings("ignore", category=th.jit.TracerWarning, module=r"torch\.distributions")
        # The default (dynamo) ONNX exporter cannot export SB3's policies: the TorchScript-based one is chosen
        warnings.filterwarnings("ignore", "You are using the legacy TorchScript-based ONNX export", DeprecationWarning)
        warnings.filterwarnings("ignore", category=DeprecationWarning, module=r"torch\.onnx")
        yield


def _write_onnx(graph: PolicyGraph, path: Path, opset_version: int) -> None:
    batch_axes = {name: {0: "batch"} for name in [*graph.input_names, "action"]}
    th.onnx.export(
        graph,
        graph.example_inputs(),
        str(path),
        input_names=list(graph.input_names),
        output_names=["action"],
        dynamic_axes=batch_axes,
        opset_version=opset_version,
        dynamo=False,
    )
