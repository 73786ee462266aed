"""
Faster optimizer steps on an optimizer's own state (so that it saves, loads and resumes as usual): the eager
step calls fused Adam's kernel directly (:class:`FunctionalAdam`); the compiled step writes Adam with ``_foreach``
ops (:func:`adam_update`) and compiles the whole gradient step, ``torch.autograd.grad`` included, as one graph
(:class:`CompiledStep`).
"""

import warnings
from collections.abc import Callable
from typing import Any, NamedTuple

import torch as th
import torch._dynamo
from torch._dynamo.exc import TorchDynamoException

# The torch.compile backend of CompiledStep (tests use "aot_eager": the same graph, without inductor's C++ build)
COMPILE_BACKEND = "inductor"
# torch.compile's mode per device type: CUDA graphs on a GPU (one launch per step), the default elsewhere
COMPILE_MODES = {"cuda": "reduce-overhead"}
# The dynamo settings of a compiled step: torch.autograd.grad (forward and backward) inside the graph instead of a
# break there; and room for many settings in one process: every setting that changes the update's code path (an
# entropy coefficient learned or fixed, a penalty on or off, a warm-start phase) gets its own graph of the one update
# function, and dynamo's default limit fails a fullgraph function's 9th
DYNAMO_CONFIG = {"trace_autograd_ops": True, "recompile_limit": 256}


class AdamTensors(NamedTuple):
    """
    The tensors of a ``torch.optim.Adam`` with one parameter group, as the compiled step takes them.

    :param params: The optimized parameters
    :param exp_avgs: Their first-moment estimates (the optimizer's ``state[p]["exp_avg"]``)
    :param exp_avg_sqs: Their second-moment estimates (``state[p]["exp_avg_sq"]``)
    :param steps: Their step counts (``state[p]["step"]``, 0-d float tensors, all equal)
    :param lr: The group's learning rate as a 0-d tensor (a float would recompile the graph when it changes)
    :param betas: Adam's ``(beta1, beta2)``
    :param eps: Adam's epsilon
    :param weight_decay: L2 penalty coefficient, added to the gradients as in ``torch.optim.Adam``
    """

    params: list[th.Tensor]
    exp_avgs: list[th.Tensor]
    exp_avg_sqs: list[th.Tensor]
    steps: list[th.Tensor]
    lr: th.Tensor
    betas: tuple[float, float]
    eps: float
    weight_decay: float


def unsupported_reason(optimizer: th.optim.Optimizer) -> str | None:
    """
    :param optimizer: An optimizer
    :return: Why :func:`adam_tensors` cannot take it, or None if it can (a plain ``torch.optim.Adam`` with one
        parameter group and a float learning rate)
    """
    if type(optimizer) is not th.optim.Adam:
        return f"it is a {type(optimizer).__name__}"
    if len(optimizer.param_groups) != 1:
        return f"it has {len(optimizer.param_groups)} parameter groups"
    group = optimizer.param_groups[0]
    options = [name for name in ("amsgrad", "maximize", "differentiable") if group[name]]
    if options:
        return f"it uses {', '.join(options)}"
    return "its learning rate is a tensor" if th.is_tensor(group["lr"]) else None


def adam_tensors(optimizer: th.optim.Optimizer) -> AdamTensors:
    """
    The state of an Adam optimizer, created as its first ``step()`` would create it if it has not stepped yet,
    so that the eager ``step()`` and :func:`adam_update` continue each other's updates and it saves as usual.

    :param optimizer: A plain ``torch.optim.Adam`` (see :func:`unsupported_reason`)
    :return: Its tensors (the optimizer's own, updated in place by :func:`adam_update`)
    """
    reason = unsupported_reason(optimizer)
    if reason is not None:
        raise ValueError(f"The optimizer must be a torch.optim.Adam with one parameter group and no options: {reason}")
    group = optimizer.param_groups[0]
    params: list[th.Tensor] = list(group["params"])
    for param in params:
        state = optimizer.state[param]
        if not state:
            state["step"] = th.zeros((), dtype=th.float32, device=param.device)
            state["exp_avg"] = th.zeros_like(param, memory_format=th.preserve_format)
            state["exp_avg_sq"] = th.zeros_like(param, memory_format=th.preserve_format)
    states = [optimizer.state[param] for param in params]
    return AdamTensors(
        params=params,
        exp_avgs=[state["exp_avg"] for state in states],
        exp_avg_sqs=[state["exp_avg_sq"] for state in states],
        steps=[state["step"] for state in states],
        lr=th.tensor(float(group["lr"]), device=params[0].device),
        betas=(float(group["betas"][0]), float(group["betas"][1])),
        eps=float(group["eps"]),
        weight_decay=float(group["weight_decay"]),
    )


class FunctionalAdam:
    """
    An optimizer's steps without ``Optimizer.step``'s Python overhead, for the gradient steps of a training loop.
    Its :class:`AdamTensors` are built once and kept while they are the optimizer's state (``load_state_dict()``
    replaces it: they are then rebuilt).

    :param optimizer: The optimizer (any: :meth:`descend` falls back to its own ``step()``)
    """

    def __init__(self, optimizer: th.optim.Optimizer):
        self.optimizer = optimizer
        self.is_plain_adam = unsupported_reason(optimizer) is None
        self._tensors: AdamTensors | None = None

    def _current_tensors(self) -> AdamTensors:
        tensors = self._tensors
        if tensors is None or self.optimizer.state.get(tensors.params[0], {}).get("exp_avg") is not tensors.exp_avgs[0]:
            tensors = self._tensors = adam_tensors(self.optimizer)
        return tensors

    def tensors(self) -> AdamTensors:
        """:return: The optimizer's tensors, with its current learning rate, for :func:`adam_update`"""
        tensors = self._current_tensors()
        tensors.lr.fill_(self.optimizer.param_groups[0]["lr"])
        return tensors

    def descend(self, loss: th.Tensor) -> None:
        """
        ``zero_grad(); loss.backward(); step()``. For a plain fused Adam, the kernel its ``step()`` runs, called
        directly on ``torch.autograd.grad``'s gradients: the same update bit for bit, but no ``.grad`` is
        stored and other tensors the loss depends on get no gradients (as if frozen).

        :param loss: A 0-d loss
        """
        group = self.optimizer.param_groups[0]
        if not (self.is_plain_adam and group["fused"]):
            self.optimizer.zero_grad()
            loss.backward()
            self.optimizer.step()
            return
        adam = self._current_tensors()
        grads = list(th.autograd.grad(loss, adam.params))
        th._foreach_add_(adam.steps, 1)
        beta1, beta2 = adam.betas
        th._fused_adam_(adam.params, grads, adam.exp_avgs, adam.exp_avg_sqs, [], adam.steps, lr=float(group["lr"]),
                        beta1=beta1, beta2=beta2, weight_decay=adam.weight_decay, eps=adam.eps, amsgrad=False,
                        maximize=False)  # fmt: skip


@th.no_grad()
def adam_update(adam: AdamTensors, grads: list[th.Tensor] | tuple[th.Tensor, ...]) -> None:
    """
    One Adam step of ``adam.params`` with ``grads``, in place: the arithmetic of ``torch.optim.Adam``
    (equal to it within float rounding).

    :param adam: The optimizer's tensors
    :param grads: One gradient per parameter
    """
    beta1, beta2 = adam.betas
    if adam.weight_decay != 0:
        grads = th._foreach_add(grads, adam.params, alpha=adam.weight_decay)
    th._foreach_add_(adam.steps, 1)
    step = adam.steps[0]
    th._foreach_lerp_(adam.exp_avgs, grads, 1 - beta1)
    th._foreach_mul_(adam.exp_avg_sqs, beta2)
    th._foreach_addcmul_(adam.exp_avg_sqs, grads, grads, value=1 - beta2)
    step_size = adam.lr / (1 - beta1**step)
    denominators = th._foreach_div(th._foreach_sqrt(adam.exp_avg_sqs), th.sqrt(1 - beta2**step))
    th._foreach_add_(denominators, adam.eps)
    updates = th._foreach_div(adam.exp_avgs, denominators)
    th._foreach_mul_(updates, step_size)
    th._foreach_sub_(adam.params, updates)


def gradient_descent(loss: th.Tensor, adam: AdamTensors) -> None:
    """
    Adam step on ``loss``: its gradients with respect to ``adam.params`` only (other networks the loss goes
    through get none, as if frozen), then :func:`adam_update`.

    :param loss: A 0-d loss
    :param adam: The optimizer's tensors
    """
    adam_update(adam, th.autograd.grad(loss, adam.params))


# What an update function steps an optimizer with: its FunctionalAdam eagerly, its tensors in a compiled step
StepOptimizer = FunctionalAdam | AdamTensors


def functional(optimizer: th.optim.Optimizer | None) -> FunctionalAdam | None:
    """:return: The :class:`FunctionalAdam` of an optimizer, or None for an optimizer that is off"""
    return None if optimizer is None else FunctionalAdam(optimizer)


def descend(loss: th.Tensor, optimizer: StepOptimizer) -> None:
    """
    One optimizer step on ``loss``, the one convention of the gradient steps: :meth:`FunctionalAdam.descend` in
    the eager step, :func:`gradient_descent` on the optimizer's tensors inside a compiled one.

    :param loss: A 0-d loss
    :param optimizer: The optimizer's :class:`FunctionalAdam`, or its :class:`AdamTensors` in a compiled step
    """
    if isinstance(optimizer, AdamTensors):
        gradient_descent(loss, optimizer)
    else:
        optimizer.descend(loss)


class CompiledStep:
    """
    A gradient step compiled as one graph (``fullgraph``: a graph break is an error; the first call compiles), that
    runs eagerly, with one warning, from the first compile that fails on: any exception of its first call, or one
    of torch's compiler on a later call that compiles another graph (a process killed while compiling can leave an
    empty file in inductor's cache, on which every later compile of that graph fails). The eager step is the same
    function, equal to the compiled one within float rounding; when it fails too, its own error is raised.

    :param step: A function doing a whole gradient step with :func:`descend` on :class:`AdamTensors`
    :param device: The device it runs on (on a GPU the graph is captured with CUDA graphs, :data:`COMPILE_MODES`)
    """

    def __init__(self, step: Callable[..., Any], device: th.device):
        self.step = step
        mode = COMPILE_MODES.get(th.device(device).type) if COMPILE_BACKEND == "inductor" else None
        self.compiled: Callable[..., Any] | None = th.compile(step, fullgraph=True, backend=COMPILE_BACKEND, mode=mode)
        self._has_run = False

    def __call__(self, *args: Any) -> Any:
        if self.compiled is None:
            return self.step(*args)
        try:
            with torch._dynamo.config.patch(DYNAMO_CONFIG):
                result = self.compiled(*args)
        except Exception as error:
            if self._has_run and not isinstance(error, TorchDynamoException):
                raise
            self.compiled = None
            result = self.step(*args)
            warnings.warn(
                f"torch.compile of the gradient step failed ({type(error).__name__}: {' '.join(str(error).split())[:200]}): "
                "the step runs eagerly from here on, the same update (inductor's cache, TORCHINDUCTOR_CACHE_DIR, may "
                "hold a file left by a process killed while compiling: delete the cache to compile again)"
            )
        self._has_run = True
        return result
