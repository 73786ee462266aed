"""sb3-contrib's BatchRenorm without a host-side branch, so that a compiled update holds it in one graph."""

import torch as th
from sb3_contrib.common.torch_layers import BatchRenorm1d


class BranchFreeBatchRenorm1d(BatchRenorm1d):
    """
    sb3-contrib's ``BatchRenorm1d`` with the same parameters, buffers and outputs, whose training-mode forward
    selects the warm-up (batch statistics) or the renormalized statistics with ``th.where`` on its step count
    instead of a Python ``if``: no host sync per forward on a GPU, and no graph break under ``torch.compile``.
    The branch that is not taken gets a zero gradient, so values and gradients are those of sb3-contrib's layer.
    """

    # sb3-contrib's buffers
    ra_mean: th.Tensor
    ra_var: th.Tensor
    steps: th.Tensor

    def forward(self, x: th.Tensor) -> th.Tensor:
        """
        :param x: Input of shape (batch, num_features)
        :return: The normalized input
        """
        if not self.training:
            return super().forward(x)
        batch_mean = x.mean(dim=0)
        batch_var = x.var(dim=0)
        running_std = (self.ra_var + self.eps).sqrt()
        scale = ((batch_var + self.eps).sqrt() / running_std).detach().clamp(1 / self.rmax, self.rmax)
        shift = ((batch_mean - self.ra_mean) / running_std).detach().clamp(-self.dmax, self.dmax)
        renormalized = self.steps > self.warmup_steps
        mean = th.where(renormalized, batch_mean - shift * batch_var.sqrt() / scale, batch_mean)
        var = th.where(renormalized, batch_var / scale**2, batch_var)
        self.ra_mean += self.momentum * (batch_mean.detach() - self.ra_mean)
        self.ra_var += self.momentum * (batch_var.detach() - self.ra_var)
        self.steps += 1
        x = (x - mean[None]) / (var[None] + self.eps).sqrt()
        return self.scale * x + self.bias if self.affine else x


def make_branch_free(module: th.nn.Module) -> list[BranchFreeBatchRenorm1d]:
    """
    Turn every ``BatchRenorm1d`` of ``module`` into a :class:`BranchFreeBatchRenorm1d`, in place (state unchanged).

    :param module: A policy or network
    :return: Its BatchRenorm layers, for :func:`set_renorm_training`
    """
    layers = [layer for layer in module.modules() if isinstance(layer, BatchRenorm1d)]
    for layer in layers:
        layer.__class__ = BranchFreeBatchRenorm1d
    return layers  # type: ignore[return-value]


def set_renorm_training(layers: list[BranchFreeBatchRenorm1d], mode: bool) -> None:
    """
    sb3-contrib's ``set_bn_training_mode`` on a list of layers found once: a compiled update cannot walk a module
    tree it has changed.

    :param layers: The layers (:func:`make_branch_free`)
    :param mode: Training mode (batch statistics, updated running statistics) or not (running statistics)
    """
    for layer in layers:
        layer.training = mode
