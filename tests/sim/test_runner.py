"""One hand-made SUMO run: units, centre positions and headings of the recording."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cftraj.sim.network import Edge, NetworkSpec, Node
from cftraj.sim.runner import simulate
from cftraj.sim.scenarios import RunSetup, VehicleSpec


@pytest.fixture(scope="module")
def straight_run():
    """A straight 600 m two-way road along x; a car and a truck go east, a car west.

    The east edge's single lane lies 1.6 m right of the node line (y = -1.6), the west
    edge's at y = +1.6; speed limit 10 m/s.
    """
    nodes = (Node("a", 0.0, 0.0), Node("b", 600.0, 0.0))
    edges = (
        Edge("east", "a", "b", 1, 10.0, 1, (), "local"),
        Edge("west", "b", "a", 1, 10.0, 1, (), "local"),
    )
    vehicles = [
        VehicleSpec(0, 0.0, "normal_car", ("east",)),
        VehicleSpec(1, 0.0, "normal_car", ("west",)),
        VehicleSpec(2, 6.0, "normal_truck", ("east",)),
    ]
    setup = RunSetup("test", NetworkSpec(nodes, edges), vehicles, 0.0, 40.0, "local")
    return simulate(setup, seed=3)


def test_centre_is_half_a_length_behind_the_front_bumper(straight_run) -> None:
    t, veh = straight_run.tracks, straight_run.vehicles
    east = t[t["lane"] == "east_0"]
    assert len(east) > 100
    # SUMO's lane position is the front bumper's distance along the lane; the lane
    # starts at the same x for both east-going vehicles, so x - lane_pos = const - L / 2.
    off = {v: (g["x"] - g["lane_pos"]).to_numpy() for v, g in east.groupby("vehicle")}
    for v in (0, 2):
        assert np.ptp(off[v]) < 1e-3  # straight lane: a constant (lane_pos is float32)
    lengths = veh["vt_length"].to_numpy()
    assert lengths[2] > 8.0 > lengths[0]  # a truck and a car
    assert off[2][0] - off[0][0] == pytest.approx(-(lengths[2] - lengths[0]) / 2, abs=1e-3)
    assert np.allclose(east["y"], -1.6, atol=1e-6)
    west = t[t["lane"] == "west_0"]
    assert np.allclose(west["y"], 1.6, atol=1e-6)
    # Going west, the centre is half a length east of the front bumper.
    front_x = 600.0 - west["lane_pos"]
    assert np.allclose(west["x"] - front_x, lengths[1] / 2, atol=1e-3)


def test_headings_speeds_and_units(straight_run) -> None:
    t = straight_run.tracks
    east, west = t[t["lane"] == "east_0"], t[t["lane"] == "west_0"]
    # Radians counter-clockwise from +x: east is 0, west is pi.
    assert np.allclose(east["heading"], 0.0, atol=1e-6)
    assert np.allclose(np.abs(west["heading"]), math.pi, atol=1e-6)
    assert np.allclose(t["vx"], t["speed"] * np.cos(t["heading"]))
    assert np.allclose(t["vy"], t["speed"] * np.sin(t["heading"]))
    # m/s, bounded by the 10 m/s limit (speedFactor up to 1.2), and frames 0.1 s apart:
    # each step moves the centre by the new speed times 0.1 s (SUMO's Euler update).
    assert t["speed"].max() <= 10.0 * 1.2 + 1e-6
    car = t[t["vehicle"] == 0].sort_values("frame")
    step = np.diff(car["x"].to_numpy())
    assert np.allclose(step, 0.1 * car["speed"].to_numpy()[1:], atol=1e-4)
    assert (np.diff(car["frame"]) == 1).all()
    # The truck departs at 6 s: its first frame is 60.
    assert t.loc[t["vehicle"] == 2, "frame"].min() == 60
    assert straight_run.collisions == []
