"""asap.ring_rod (a ring's rest shape) and asap.plants.make_plant (a plant by name)."""

from __future__ import annotations

import numpy as np
import pytest

import asap
from asap import plants


@pytest.mark.parametrize("n", [3, 7, 40, 61])
def test_a_ring_of_given_length_has_that_perimeter_and_equal_edges(n):
    ring = asap.ring_rod(n, 1.7)
    edges = np.linalg.norm(np.roll(ring, -1, axis=0) - ring, axis=1)
    assert float(asap.rod_length(ring, closed=True)) == pytest.approx(1.7, rel=1e-13)
    np.testing.assert_allclose(edges, 1.7 / n, rtol=1e-12)
    # counter-clockwise, node 0 on the +x axis, centred on the origin
    assert ring[0, 1] == 0.0 and ring[0, 0] > 0
    assert ring[0, 0] * ring[1, 1] - ring[0, 1] * ring[1, 0] > 0
    np.testing.assert_allclose(ring.mean(axis=0), 0.0, atol=1e-15)


def test_a_ring_of_given_radius_lies_on_that_circle():
    ring = asap.ring_rod(12, radius=0.25)
    np.testing.assert_allclose(np.hypot(*ring.T), 0.25, rtol=1e-15)
    # a polygon inscribed in the circle is shorter than the circle
    assert float(asap.rod_length(ring, closed=True)) < 2 * np.pi * 0.25


def test_a_ring_is_a_valid_closed_rest_for_the_model():
    model = asap.ASAPModel(asap.ring_rod(20, 1.0), closed=True)
    # four rigid/similarity null directions, as for every rest shape
    assert model.null_space.shape[1] == 4


@pytest.mark.parametrize(
    "args, kwargs, match",
    [
        ((10,), {}, "length .* or its radius"),
        ((10, 1.0), {"radius": 1.0}, "not both"),
        ((2, 1.0), {}, "at least 3 nodes"),
        ((10, -1.0), {}, "length"),
        ((10,), {"radius": float("nan")}, "radius"),
        ((10.0, 1.0), {}, "integer"),
    ],
)
def test_a_bad_ring_is_refused_with_a_sentence(args, kwargs, match):
    with pytest.raises(ValueError, match=match):
        asap.ring_rod(*args, **kwargs)


def test_make_plant_builds_each_plant_with_its_own_parameters():
    rest = asap.straight_rod(12, 1.0)
    rig = asap.Rig.both_ends(12)
    kinds = {"asap": asap.ASAPRod, "arap": asap.ARAPRod, "elastic": asap.ElasticRod}
    for name, cls in kinds.items():
        assert type(plants.make_plant(name, rest, rig)) is cls
    rod = plants.make_plant("elastic", rest, rig, EA=123.0, EI=4.5, weight=0.1)
    assert (rod.EA, rod.EI, rod.weight) == (123.0, 4.5, 0.1)
    assert plants.make_plant("arap", rest, rig, strict=False).strict is False
    # the same equilibrium as the class built directly
    goal = [[0.0, 0.0], [0.8, 0.2]]
    np.testing.assert_array_equal(
        plants.make_plant("elastic", rest, rig).equilibrium(goal),
        asap.ElasticRod(rest, rig).equilibrium(goal),
    )


def test_make_plant_takes_a_ring_rig_or_the_constrained_nodes():
    ring = asap.ring_rod(12, 1.0)
    rod = plants.make_plant("arap", ring, asap.Rig.ring(12, 2))
    assert rod.closed
    rod = plants.make_plant("elastic", asap.straight_rod(12, 1.0), [11, 0])
    assert rod.constrained == [11, 0]


def test_the_elastic_rods_share_one_nominal_stiffness():
    rest = asap.straight_rod(12, 1.0)
    rod = asap.ElasticRod(rest, [0, 11])
    assert (rod.EA, rod.EI) == (plants.EA, plants.EI)


def test_make_plant_refuses_an_unknown_name_or_parameter():
    rest = asap.straight_rod(12, 1.0)
    rig = asap.Rig.both_ends(12)
    with pytest.raises(ValueError, match="unknown plant 'rubber': use one of asap, arap"):
        plants.make_plant("rubber", rest, rig)
    with pytest.raises(
        ValueError, match=r"unknown parameter E of the .elastic. plant .*use closed, EA, EI"
    ):
        plants.make_plant("elastic", rest, rig, E=1.0)
    with pytest.raises(ValueError, match=r"unknown parameter tol .*'asap' plant"):
        plants.make_plant("asap", rest, rig, tol=1e-3)
