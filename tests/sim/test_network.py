"""Plain-XML networks compiled by netconvert."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from cftraj.sim.network import (
    Edge,
    NetworkSpec,
    Node,
    build_network,
    netconvert_args,
    sample_between,
    wave,
)
from cftraj.sim.scenarios import SCENARIOS, make_setup
from cftraj.sim.sumo import SimulationError


def test_wave_is_smooth_at_cuts() -> None:
    road = wave(50.0, 2000.0, 0.3)
    assert road(0.0) == (0.0, 0.0)
    # Slopes just before and after an arbitrary node agree (no kink).
    x, h = 1300.0, 1e-3
    before = (road(x)[1] - road(x - h)[1]) / h
    after = (road(x + h)[1] - road(x)[1]) / h
    assert before == pytest.approx(after, abs=1e-3)
    pts = sample_between(road, 0.0, 100.0, step=25.0)
    assert [p[0] for p in pts] == [25.0, 50.0, 75.0]


def test_rotation_keeps_lengths() -> None:
    setup = make_setup("local", np.random.default_rng(0), 60.0)
    spec = setup.network
    turned = spec.rotated(1.0)
    a, b = spec.nodes
    ra, rb = turned.nodes
    assert math.dist((a.x, a.y), (b.x, b.y)) == pytest.approx(math.dist((ra.x, ra.y), (rb.x, rb.y)))


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_every_scenario_network_builds(scenario: str, tmp_path: Path) -> None:
    setup = make_setup(scenario, np.random.default_rng(1), 60.0, variant=1)
    net = build_network(setup.network, tmp_path)
    text = net.read_text()
    assert "<net " in text
    for e in setup.network.edges:
        assert f'<edge id="{e.id}"' in text
    if setup.network.opposites:
        # --opposites.guess links the two directions for overtaking.
        assert "<neigh " in text
    # Plain XML inputs stay beside the net (nothing binary is committed).
    assert (tmp_path / "net.nod.xml").is_file() and (tmp_path / "net.edg.xml").is_file()


def test_netconvert_gets_an_argument_list_and_reports_errors(tmp_path: Path) -> None:
    spec = NetworkSpec(nodes=(), edges=())
    args = netconvert_args(spec, tmp_path / "a.nod.xml", tmp_path / "a.edg.xml", tmp_path / "o")
    assert all(isinstance(a, str) for a in args)
    # An edge between nodes that do not exist.
    bad = NetworkSpec(nodes=(Node("a", 0.0, 0.0),), edges=(Edge("x", "a", "nope", 1, 10.0),))
    with pytest.raises(SimulationError, match="netconvert failed"):
        build_network(bad, tmp_path)
