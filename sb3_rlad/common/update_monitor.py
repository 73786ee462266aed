"""The statistics of an offline algorithm's updates and its divergence guard, kept on the device without a host sync."""

import torch as th

# The first bad update of a check that never failed
NEVER = th.iinfo(th.long).max


class DivergenceError(RuntimeError):
    """Training produced a non-finite loss or Q-values beyond the configured bound."""


class UpdateMonitor:
    """
    Sums the statistics of the updates between two log dumps and watches each update for divergence, in a dozen tensor
    ops and no host sync per update: a loss that is not finite, or a Q-value beyond ``max_abs_q`` in magnitude.

    :param device: The device of the updates' tensors
    :param max_abs_q: The bound on ``|Q|``
    :param owner: The name the errors give the model (its class)
    """

    def __init__(self, device: th.device, max_abs_q: float, owner: str):
        self.device, self.max_abs_q, self.owner = device, max_abs_q, owner
        # Sums and counts by the tuple of names an update logs (an update with a delayed actor loss has its own), each
        # sum one tensor: an update adds to it with one op whatever the number of names
        self._sums: dict[tuple[str, ...], th.Tensor] = {}
        self._counts: dict[tuple[str, ...], int] = {}
        # A float32 sum of a few thousand updates drifts in its fifth digit (a fixed ent_coef of 0.05 read 0.050002)
        self._dtype = th.float32 if device.type == "mps" else th.float64
        # By an update's checks (its loss names, and whether it has Q-values): the label of each check (each loss is
        # finite, then the largest |Q| is below max_abs_q), its bound, and the first update that failed it (NEVER: none)
        self._labels: dict[tuple[tuple[str, ...], bool], list[str]] = {}
        self._bounds: dict[tuple[tuple[str, ...], bool], th.Tensor] = {}
        self._first_bad: dict[tuple[tuple[str, ...], bool], th.Tensor] = {}

    def record(self, update: int, losses: dict[str, th.Tensor], q_values: th.Tensor | None) -> None:
        """
        Add one update's statistics and checks.

        :param update: The update's number (the one a :class:`DivergenceError` names)
        :param losses: 0-d losses and statistics by name, each checked to be finite
        :param q_values: The critic's Q-values of the batch, or None (no critic): their largest ``|Q|`` and their mean
            are recorded as ``abs_q_max`` and ``mean_q``, the first checked against ``max_abs_q``
        """
        q_statistics = {} if q_values is None else {"abs_q_max": q_values.abs().amax(), "mean_q": q_values.mean()}
        statistics = {**losses, **q_statistics}
        names = tuple(statistics)
        values = th.stack(tuple(statistics.values())).detach()
        total = self._sums.get(names)
        self._sums[names] = values.to(self._dtype) if total is None else total + values
        self._counts[names] = self._counts.get(names, 0) + 1
        checks = (tuple(losses), q_values is not None)
        bounds = self._bounds.get(checks)
        if bounds is None:
            bounds = self._add_checks(checks)
        # |x| < inf fails for inf and NaN: one comparison checks the losses' finiteness and the Q bound
        bad = ~(values[: len(bounds)].abs() < bounds)
        self._first_bad[checks] = th.minimum(self._first_bad[checks], th.where(bad, update, NEVER))

    def _add_checks(self, checks: tuple[tuple[str, ...], bool]) -> th.Tensor:
        """:return: The bounds of the checks of an update with these loss names (and Q-values or not), set up"""
        loss_names, has_q_values = checks
        self._labels[checks] = [f"{name} is not finite" for name in loss_names]
        if has_q_values:
            self._labels[checks].append(f"a Q-value exceeds max_abs_q={self.max_abs_q:g} in magnitude")
        bounds = [th.inf] * len(loss_names) + [self.max_abs_q] * has_q_values
        self._bounds[checks] = th.tensor(bounds, device=self.device)
        self._first_bad[checks] = th.full((len(bounds),), NEVER, dtype=th.long, device=self.device)
        return self._bounds[checks]

    def means(self) -> dict[str, float]:
        """:return: The mean of each statistic over the updates recorded since the last :meth:`clear` (one host sync)"""
        sums: dict[str, float] = {}
        counts: dict[str, int] = {}
        for names, total in self._sums.items():
            for name, value in zip(names, total.tolist(), strict=True):
                sums[name] = sums.get(name, 0.0) + value
                counts[name] = counts.get(name, 0) + self._counts[names]
        return {name: total / counts[name] for name, total in sums.items()}

    def clear(self) -> None:
        """Start the sums of the next log dump (the checks go on)."""
        self._sums, self._counts = {}, {}

    def check(self) -> None:
        """Raise a :class:`DivergenceError` naming the first bad update and the quantity, if any update was bad."""
        failed = [
            (update, check, labels)
            for checks, labels in self._labels.items()
            for check, update in enumerate(self._first_bad[checks].tolist())
            if update != NEVER
        ]
        if failed:
            update, check, labels = min(failed)  # the first bad update; its first failed check
            raise DivergenceError(
                f"{self.owner} diverged at gradient step {update}: {labels[check]}; "
                "the last saved checkpoint is the last good model"
            )
