"""Per-vehicle driver parameters: documented ranges, SUMO's constraints, the vType XML."""

from __future__ import annotations

import numpy as np
import pytest

from cftraj.sim.drivers import (
    ATTRIBUTES,
    PROFILES,
    STEP_LENGTH,
    Range,
    is_truck,
    profile_ranges,
    sample_vtype,
    vtype_xml,
)


@pytest.mark.parametrize("profile", sorted(PROFILES))
def test_samples_stay_in_documented_ranges(profile: str) -> None:
    rng = np.random.default_rng(1)
    ranges = PROFILES[profile]
    for _ in range(200):
        v = sample_vtype(profile, rng)
        assert set(v) == set(ATTRIBUTES)
        for name, value in v.items():
            r = ranges[name]
            if name == "actionStepLength":
                # Rounded to whole steps: within half a step of the range.
                assert r.low - STEP_LENGTH / 2 - 1e-9 <= value <= r.high + STEP_LENGTH / 2 + 1e-9
                assert abs(value / STEP_LENGTH - round(value / STEP_LENGTH)) < 1e-9
            elif name == "emergencyDecel":
                assert value >= v["decel"]
            else:
                assert r.low - 5e-4 <= value <= r.high + 5e-4, (name, value, r)


def test_aggressive_reaction_interval_exceeds_headway() -> None:
    rng = np.random.default_rng(2)
    for profile in ("aggressive_car", "aggressive_truck"):
        for _ in range(500):
            v = sample_vtype(profile, rng)
            assert v["actionStepLength"] > v["tau"]
            assert v["lcAssertive"] > 3
    assert PROFILES["aggressive_car"]["minGap"].high <= PROFILES["normal_car"]["minGap"].low
    assert PROFILES["aggressive_car"]["sigma"].low > PROFILES["normal_car"]["sigma"].high


def test_vtype_xml_writes_the_stored_values() -> None:
    v = sample_vtype("normal_truck", np.random.default_rng(3))
    xml = vtype_xml("t7", "normal_truck", v)
    assert xml.startswith('<vType id="t7" vClass="truck"')
    for name in ATTRIBUTES:
        assert f'{name}="{v[name]:g}"' in xml
        assert float(f"{v[name]:g}") == pytest.approx(v[name], abs=1e-9)
    assert is_truck("normal_truck") and not is_truck("normal_car")


def test_ranges_json_and_validation() -> None:
    ranges = profile_ranges()
    assert ranges["aggressive_car"]["tau"] == [0.2, 0.6]
    with pytest.raises(ValueError):
        Range(2.0, 1.0)
