"""asap.LoopSettings: the closed loop's settings, validated once."""

from __future__ import annotations

import dataclasses

import pytest

import asap


def test_defaults_replace_and_round_trip():
    s = asap.LoopSettings()
    assert (s.dt, s.steps, s.tol, s.noise, s.delay) == (0.05, 2000, 1e-4, 0.0, 0)
    t = s.replace(dt=0.1, seed=[1, 2, 3])
    assert t.dt == 0.1 and t.seed == (1, 2, 3) and s.dt == 0.05
    assert asap.LoopSettings.from_dict(t.to_dict()) == t
    assert dataclasses.replace(t, delay=3).delay == 3
    with pytest.raises(ValueError, match="unknown loop setting"):
        s.replace(gain=2.0)
    with pytest.raises(ValueError, match="unknown loop setting"):
        asap.LoopSettings.from_dict({"speed": 1.0})


@pytest.mark.parametrize(
    "field, value, message",
    [
        ("dt", 0.0, "dt must be a positive"),
        ("dt", float("nan"), "dt must be a positive"),
        ("steps", 2.5, "whole number"),
        ("steps", -1, ">= 0"),
        ("steps", True, "integer"),
        ("tol", float("inf"), "tol must be a non-negative finite"),
        ("tol", -1.0, "tol must be a non-negative"),
        ("max_speed", 0.0, "max_speed must be a positive"),
        ("max_rate", float("inf"), "max_rate must be a positive"),
        ("max_strain", -0.1, "max_strain must be a positive"),
        ("noise", -1e-3, "noise"),
        ("delay", 2.5, "whole number"),
        ("delay", -1, ">= 0"),
        ("seed", -3, ">= 0"),
        ("seed", "abc", "integer"),
        ("dt", "0.1", "must be a number"),
        ("dt", 1j, "real number"),
    ],
)
def test_bad_values_name_the_setting(field, value, message):
    with pytest.raises(ValueError, match=message) as info:
        asap.LoopSettings(**{field: value})
    assert field in str(info.value)
    with pytest.raises(ValueError, match=message):  # the same check through simulate
        rest = asap.straight_rod(8, 1.0)
        asap.simulate(
            asap.ShapeController(rest, [4], asap.Rig(gripped=[0, 7])),
            asap.ARAPRod(rest, [0, 7]),
            rest[[4]],
            **{field: value},
        )


def test_simulate_takes_settings_or_overrides():
    rest = asap.straight_rod(20, 1.0)
    rig = asap.Rig.both_ends(20)
    target = [[0.5, 0.05]]
    a = asap.simulate(
        asap.ShapeController(rest, [10], rig),
        asap.ARAPRod(rest, rig),
        target,
        asap.LoopSettings(dt=0.1, steps=50),
    )
    b = asap.simulate(
        asap.ShapeController(rest, [10], rig), asap.ARAPRod(rest, rig), target, dt=0.1, steps=50
    )
    assert a.settings == b.settings and a.steps == b.steps
    assert (a.errors == b.errors).all()
    with pytest.raises(ValueError, match="LoopSettings"):
        asap.simulate(
            asap.ShapeController(rest, [10], rig), asap.ARAPRod(rest, rig), target, {"dt": 0.1}
        )
