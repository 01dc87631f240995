"""The FLOP accounting of ``benchmarks/perf/roofline.py``, against hand-worked counts."""

from __future__ import annotations

import pytest
import torch

from tests._benchmarks import load_benchmark


@pytest.fixture(scope="module")
def roofline():
    return load_benchmark("roofline")


def test_lstm_flops_are_counted(roofline) -> None:
    # oneDNN's fused LSTM is invisible to the counter; the count must still see it:
    # per step and row, 4H gates of (I + H) inputs, two FLOPs per multiply-add.
    torch.manual_seed(0)
    lstm = torch.nn.LSTM(5, 7, batch_first=True)
    x = torch.randn(3, 4, 5)
    with torch.no_grad():
        total, _ = roofline.count_flops(lambda: lstm(x))
    assert total == 2 * 4 * 7 * (5 + 7) * 4 * 3


def test_repeated_inputs_only_for_constant_sequences(roofline) -> None:
    lstm = torch.nn.LSTM(5, 7, batch_first=True)
    rep = roofline.RepeatedInputs(lstm)
    with torch.no_grad():
        lstm(torch.randn(3, 1, 5).expand(-1, 4, -1))
        assert rep.flops == 2 * 4 * 7 * 5 * (4 - 1) * 3
        lstm(torch.randn(3, 4, 5))
    assert rep.flops == 2 * 4 * 7 * 5 * 3 * 3
    rep.close()
    with torch.no_grad():
        lstm(torch.zeros(3, 4, 5))
    assert rep.flops == 2 * 4 * 7 * 5 * 3 * 3


def test_parts_split_the_forward(roofline) -> None:
    class Net(torch.nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.a = torch.nn.Linear(4, 6)
            self.b = torch.nn.Sequential(torch.nn.Linear(6, 2))

        def forward(self, x):  # type: ignore[no-untyped-def]
            return self.b(self.a(x))

    net, x = Net(), torch.randn(10, 4)
    with torch.no_grad():
        total, parts = roofline.count_flops(lambda: net(x), "Net")
    assert parts == {"a": 2 * 10 * 4 * 6, "b": 2 * 10 * 6 * 2}
    assert total == sum(parts.values())
