"""asap.predict: the offline prediction that never sees the rod, and the loop's own outcome."""

from __future__ import annotations

import inspect

import numpy as np
import pytest

import asap
from asap import prediction

N = 20
REST = asap.straight_rod(N, 1.0)
ENDS = asap.Rig.both_ends(N)


def reachable(rig, state_shift, servoed, rest=REST, plant=None):
    """Targets the ASAP model (or ``plant``) reaches with the grippers moved from rest."""
    plant = plant or asap.ASAPRod(rest, rig)
    q = plant.equilibrium(rig.positions(rig.state(rest) + state_shift, rest))
    return q[servoed]


def test_the_signature_takes_no_plant():
    params = inspect.signature(asap.predict).parameters
    assert list(params)[:4] == ["rest", "rig", "servoed", "targets"]
    assert not {"plant", "rod", "J_plant"} & set(params)
    # and a plant passed as the model is refused
    with pytest.raises(ValueError, match="never takes the rod itself"):
        asap.predict(REST, ENDS, [10], [[0.5, 0.05]], model=asap.ElasticRod(REST, ENDS))


def test_on_the_asap_model_every_rate_is_one_and_it_arrives():
    # law (11) is exact on the ASAP rod: J* = J, so J* K J^+ = K
    targets = reachable(ENDS, [[0.05, 0.1], [-0.05, 0.0]], [6, 13])
    p = asap.predict(REST, ENDS, [6, 13], targets, model="asap", gain=0.7)
    assert p.arrives is True and p.reason == "arrives" and p.outcome == "arrived"
    np.testing.assert_allclose(p.rates, 0.7, atol=1e-9)
    assert p.final_error <= prediction.PREDICT_LOOP.tol and p.steps == len(p.errors) - 1
    assert p.score > 0


def test_a_reversed_sign_jacobian_fails():
    # a ring pinched by two position grippers: the points half-way between them move the
    # other way than the ASAP model believes (the rate of the pinched ring is -0.918)
    n = 40
    ring = asap.ring_rod(n, 1.0)
    rig = asap.Rig.ring(n, 2)
    rod = asap.ElasticRod(ring, rig, EA=4e5)
    targets = reachable(rig, -0.05 * rig.state(ring), [10, 30], ring, plant=rod)
    free = prediction.PREDICT_LOOP.replace(max_strain=None)  # nothing stops the robot
    p = asap.predict(ring, rig, [10, 30], targets, settings=free)
    assert p.arrives is False and p.reason == "unstable"
    assert p.rates[0].real.min() < -0.8  # the theory's -0.918, at the start
    assert p.score < 0
    # the robot's force limit stops it before that
    limited = asap.predict(ring, rig, [10, 30], targets)
    assert limited.arrives is False and limited.reason == "strain"


def test_an_unreachable_under_actuated_target_gives_the_error_floor():
    # three servoed nodes (6 features), two position grippers (4 inputs): the loop ends where
    # J^+ e = 0, so on the ASAP rod at the part of e0 outside range(J), whatever the path
    servoed = [5, 10, 14]
    targets = REST[servoed] + [[0.0, 0.05], [0.0, -0.05], [0.0, 0.05]]
    J = asap.servo_jacobian(asap.ASAPModel(REST), [0, N - 1], servoed)
    e0 = (REST[servoed] - targets).ravel()
    floor = float(np.linalg.norm(e0 - J @ np.linalg.lstsq(J, e0, rcond=None)[0]))
    for model in ("asap", "elastic"):
        p = asap.predict(REST, ENDS, servoed, targets, model=model)
        assert p.arrives is False and p.reason == "stalls" and p.steps is None
        assert p.final_error == pytest.approx(floor, rel=1e-3)


def test_the_loop_stalls_at_the_floor_the_prediction_gave():
    servoed = [5, 10, 14]
    targets = REST[servoed] + [[0.0, 0.05], [0.0, -0.05], [0.0, 0.05]]
    p = asap.predict(REST, ENDS, servoed, targets)
    rod = asap.ARAPRod(asap.imperfect_rest(REST), ENDS)  # the rod: another class than the model
    ctrl = asap.ShapeController(REST, servoed, ENDS)
    rec = asap.simulate(ctrl, rod, targets, prediction.PREDICT_LOOP.replace(stall=50))
    assert rec.outcome == "stalled" and "stalled after" in rec.reason
    assert rec.residual == pytest.approx(p.final_error, rel=0.2)


def test_pose_grippers_and_a_ring_are_predicted():
    clamp = asap.Rig(grippers=[(N - 2, N - 1)], anchored=[0, 1])
    targets = reachable(clamp, [[-0.05, 0.1, 0.3]], [10])
    p = asap.predict(REST, clamp, [10], targets, model="asap")
    assert (p.arrives and p.side == 0) or p.side in (1, -1)
    ring = asap.ring_rod(30, 1.0)
    rig = asap.Rig.ring(30, 3)
    t = reachable(rig, 0.02 * rig.state(ring), [5, 15, 25], ring, plant=asap.ARAPRod(ring, rig))
    p = asap.predict(ring, rig, [5, 15, 25], t)
    assert p.side == 0 and p.reason in prediction.REASONS


def test_a_model_rod_is_bent_towards_the_targets():
    up = prediction.toward_targets(REST, [10], np.array([[0.5, 0.1]]))
    down = prediction.toward_targets(REST, [10], np.array([[0.5, -0.1]]))
    assert up[10, 1] > 0 > down[10, 1]
    assert abs(up[10, 1]) == pytest.approx(prediction.SEED_AMPLITUDE, rel=0.05)
    np.testing.assert_array_equal(up[[0, -1]], REST[[0, -1]])
    np.testing.assert_allclose(up, REST, atol=1.01 * prediction.SEED_AMPLITUDE)
    away = prediction.toward_targets(REST, [10], np.array([[0.5, 0.1]]), -1e-6)
    np.testing.assert_allclose(away, down)


def test_the_default_model_is_a_nearly_inextensible_elastic_rod():
    rod = asap.ModelRod().build(REST, ENDS)
    assert isinstance(rod, asap.ElasticRod) and rod.strict is False
    assert rod.EA * 1.0**2 / rod.EI == pytest.approx(prediction.NOMINAL_STRETCH)
    assert asap.ModelRod("elastic", {"EA": 5.0}).build(REST, ENDS).EA == 5.0


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(model="rubber"), "unknown model kind"),
        (dict(settings={"dt": 0.1}), "LoopSettings"),
        (dict(gain=-1.0), "positive"),
        (dict(targets=[[0.5, np.nan]]), "NaN"),
    ],
)
def test_bad_input_is_refused(kwargs, match):
    args = dict(rest=REST, rig=ENDS, servoed=[10], targets=[[0.5, 0.05]]) | kwargs
    with pytest.raises(ValueError, match=match):
        asap.predict(**args)
    with pytest.raises(ValueError, match="never strict"):
        asap.ModelRod("elastic", {"strict": True})
    with pytest.raises(ValueError, match="rig must be an asap.Rig"):
        asap.predict(REST, [0, N - 1], [10], [[0.5, 0.05]])


def test_convergence_rates_with_the_laws_damped_inverse():
    J = np.array([[1.0, 0.0], [0.0, 1e-5]])  # worse conditioned than the law's threshold
    plain = asap.convergence_rates(J, J)
    damped = asap.convergence_rates(J, J, damping=1e-3)
    np.testing.assert_allclose(plain.real, [1.0, 1.0])
    # the damped inverse (lambda^2 = eps^2 - sigma_min^2, eps = 1e-3 sigma_max) gives each
    # direction sigma^2 / (sigma^2 + lambda^2) of its rate
    lam2 = 1e-6 - 1e-10
    s2 = np.array([1e-10, 1.0])
    np.testing.assert_allclose(sorted(damped.real), s2 / (s2 + lam2), rtol=1e-9)


def test_record_outcomes_and_the_stall_detector():
    ctrl = asap.ShapeController(REST, [10], ENDS)
    rod = asap.ARAPRod(REST, ENDS)
    loop = asap.LoopSettings(dt=0.1, steps=400, tol=1e-3, max_speed=0.1)
    arrived = asap.simulate(ctrl, rod, [[0.5, 0.05]], loop)
    assert arrived.outcome == "arrived" and arrived.reason.startswith("arrived after")
    rod.reset()
    short = asap.simulate(ctrl, rod, [[0.5, 0.05]], loop.replace(steps=3))
    assert short.outcome == "out of budget"
    # a diverging gain: raised by default, recorded on request
    wild = asap.ShapeController(REST, [10], ENDS, gain=50.0)
    with pytest.raises(asap.LoopDiverged):
        asap.simulate(wild, asap.ARAPRod(REST, ENDS), [[0.5, 0.05]], dt=0.1, steps=200)
    rec = asap.simulate(
        wild, asap.ARAPRod(REST, ENDS), [[0.5, 0.05]], dt=0.1, steps=200, on_divergence="stop"
    )
    assert rec.outcome == "diverged" and "gain * dt" in rec.reason
    with pytest.raises(ValueError, match="on_divergence"):
        asap.LoopSettings(on_divergence="ignore")
    with pytest.raises(ValueError, match="stall"):
        asap.LoopSettings(stall=1)
    with pytest.raises(ValueError, match="stall_drop"):
        asap.LoopSettings(stall_drop=1.5)
    # settings stored before the stall detector existed read back equal
    assert "stall" not in asap.LoopSettings().to_dict()
    assert asap.LoopSettings.from_dict(asap.LoopSettings(stall=9).to_dict()).stall == 9


def test_a_robot_stopped_by_stretching_is_predicted_so():
    # one servoed node near an end, grippers at both ends pushed together and lifted: the
    # rates are positive, but the offline law pulls the grippers apart and the 2 % strain
    # limit stops it; without the limit the model arrives
    n = 40
    rest = asap.straight_rod(n, 1.0)
    rig = asap.Rig.both_ends(n)
    rod = asap.ARAPRod(asap.imperfect_rest(rest), rig)
    start = rig.state(rest)
    goal = start + [[0.0, 0.0], [-0.49, 0.151]]
    for t in np.linspace(0.0, 1.0, 21)[1:]:
        q = rod.equilibrium(rig.positions((1 - t) * start + t * goal, rest))
    targets = q[[5]]
    p = asap.predict(rest, rig, [5], targets)
    assert p.arrives is False and p.reason == "strain"
    assert p.max_stretch > 1.0 + 0.95 * prediction.PREDICT_LOOP.max_strain
    free = asap.predict(rest, rig, [5], targets, settings=prediction.PREDICT_LOOP.replace(
        max_strain=None, steps=400))  # fmt: skip
    assert free.arrives is True
