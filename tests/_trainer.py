"""Running a test's own callback inside the trainer that ``cftraj.train`` builds."""

from __future__ import annotations

from contextlib import AbstractContextManager
from typing import Any
from unittest import mock


def with_callback(callback: Any) -> AbstractContextManager[Any]:
    """Within it, every ``lightning.pytorch.Trainer`` gets ``callback`` after its own
    callbacks (so it runs after the checkpoint callbacks of the same hook)."""
    import lightning.pytorch as pl

    real = pl.Trainer.__init__

    def init(self: pl.Trainer, *args: Any, **kwargs: Any) -> None:
        real(self, *args, **{**kwargs, "callbacks": [*kwargs["callbacks"], callback]})

    return mock.patch.object(pl.Trainer, "__init__", init)
