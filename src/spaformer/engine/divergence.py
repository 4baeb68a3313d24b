"""When training has diverged: the rule that stops a run before a diverged epoch is saved.

Training **diverges** when

* a step's prediction or training loss is NaN or infinite, or
* an epoch's mean training loss exceeds ``EXPLODE_FACTOR`` (100) times the run's **reference
  loss**: the loss of its first training step, i.e. of the untrained model (the loss a model starts
  from; a run that ends an epoch 100 times worse than where it started has exploded), or
* after an epoch, a weight of the model is NaN or infinite.

The reference is kept in every checkpoint (``loss_reference``), so a resumed run uses the same one
(a checkpoint of an older spaformer without it: the first epoch's mean loss of its history). The
check of an epoch runs before its validation and its checkpoints, so a diverged epoch is never
saved as ``best`` or ``last``; :class:`DivergenceError` names the epoch, the step and the loss.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterable, Mapping
from typing import Any

import torch

from spaformer.engine.checkpoint import newest_complete

EXPLODE_FACTOR = 100.0


class TrainingError(RuntimeError):
    """Training cannot go on (e.g. the loss became NaN); the last good checkpoint is kept."""


class DivergenceError(TrainingError, ValueError):
    """The training loss became non-finite or exploded (see the module docstring). A ValueError too:
    the experiment's settings (e.g. optim.lr) are at fault, so the CLI reports it on one line."""


class DivergenceGuard:
    """Applies the module docstring's rule. ``keep``: the path of the checkpoint that is kept,
    named in the error message."""

    def __init__(self, keep: str | os.PathLike, reference: float | None = None, factor: float = EXPLODE_FACTOR):
        self.keep, self.reference, self.factor = keep, reference, factor

    @classmethod
    def from_checkpoint(cls, keep: str | os.PathLike, meta: Mapping[str, Any]) -> DivergenceGuard:
        """The guard of a resumed run: the reference of its checkpoint ``meta``."""
        ref = meta.get("loss_reference")
        if not isinstance(ref, int | float):
            history = meta.get("history") or []
            ref = history[0].get("train_total") if history and isinstance(history[0], dict) else None
        return cls(keep, float(ref) if isinstance(ref, int | float) and math.isfinite(ref) else None)

    def _stop(self, what: str, epoch: int, step: int | None) -> DivergenceError:
        at = f"epoch {epoch}" + (f", step {step}" if step is not None else "")
        kept = (f"the last good checkpoint {self.keep} is kept" if newest_complete(self.keep) is not None
                else "no checkpoint had been saved yet")
        return DivergenceError(f"training diverged at {at}: {what}; stopped, and {kept} (try a lower optim.lr)")

    def check_step(self, loss: torch.Tensor, epoch: int, step: int) -> None:
        """After the loss of 1-based ``step`` in 1-based ``epoch``: stop on NaN/inf; the first finite
        loss of a run becomes its reference."""
        value = float(loss.detach())
        if not math.isfinite(value):
            raise self._stop(f"the training loss became {value}", epoch, step)
        if self.reference is None:
            self.reference = value

    def check_prediction(self, pred: torch.Tensor, epoch: int, step: int) -> None:
        """Before the loss of a step: NaN/inf predictions (the weights have diverged) stop training
        here, before the loss functions refuse them with a message about coordinates."""
        if isinstance(pred, torch.Tensor) and pred.is_floating_point() and not torch.isfinite(pred).all():
            raise self._stop("the model predicted NaN or infinite values", epoch, step)

    def check_epoch(self, mean_loss: float, epoch: int, parameters: Iterable[torch.Tensor]) -> None:
        """After 1-based ``epoch``, before it is validated or saved."""
        if not math.isfinite(mean_loss):
            raise self._stop(f"the mean training loss became {mean_loss}", epoch, None)
        if self.reference is not None and mean_loss > self.factor * self.reference:
            raise self._stop(f"the mean training loss {mean_loss:.4g} exploded to more than {self.factor:g} times "
                             f"the run's first loss {self.reference:.4g}", epoch, None)
        for p in parameters:
            if not torch.isfinite(p.detach()).all():
                raise self._stop("a model weight became NaN or infinite", epoch, None)
