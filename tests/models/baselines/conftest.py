"""One intra-op thread for these tests: the models are tiny, and with several threads
on a busy machine OpenMP's waiting threads slow small LSTM calls down many times over."""

from __future__ import annotations

from collections.abc import Iterator

import pytest
import torch


@pytest.fixture(autouse=True)
def _one_thread() -> Iterator[None]:
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)
