"""benchmarks/studies/encoder_probe.py: the linear probe and the empty-grid switch."""

from __future__ import annotations

import numpy as np
import pytest

import cftraj.models.social as social
from cftraj.models.components import GridSpec
from tests._benchmarks import load_benchmark
from tests.models.components._batches import random_batch

encoder_probe = load_benchmark("encoder_probe")


def test_probe_r2_against_numpy_lstsq() -> None:
    rng = np.random.default_rng(0)
    x = rng.normal(size=(400, 5))
    y = x @ np.array([1.0, -2.0, 0.5, 0.0, 3.0]) + 0.7 + 0.5 * rng.normal(size=400)
    train, val = (x[:300], y[:300]), (x[300:], y[300:])
    r2_train, r2_val = encoder_probe.probe_r2(train, val)
    # Independent: ordinary least squares (the ridge's λ = 0.1 is negligible here).
    xa = np.c_[train[0], np.ones(300)]
    w, *_ = np.linalg.lstsq(xa, train[1], rcond=None)
    pred = np.c_[val[0], np.ones(100)] @ w
    assert abs(r2_val - (1 - ((pred - val[1]) ** 2).mean() / val[1].var())) < 1e-3
    assert 0.9 < r2_train < 1 and 0.9 < r2_val < 1
    # A target the features do not hold scores about 0 on held-out rows.
    noise = (train[0], rng.normal(size=300)), (val[0], rng.normal(size=100))
    assert encoder_probe.probe_r2(*noise)[1] < 0.1


def test_empty_grid_empties_and_restores() -> None:
    batch = random_batch(seed=11, counts=[6, 9, 4])
    spec = GridSpec.metric(13, 3, 2.0)
    original = social.grid_pairs
    assert social.grid_pairs(batch, spec).focal.numel() > 10
    with encoder_probe.empty_grid():
        assert social.grid_pairs(batch, spec).focal.numel() == 0
    assert social.grid_pairs is original


def test_a_benchmark_may_not_shadow_the_standard_library() -> None:
    # A script named encodings.py replaced the stdlib's codecs package in sys.modules.
    with pytest.raises(ValueError, match="shadows the standard library"):
        load_benchmark("encodings")
