"""The guarded Broyden source and the controller chosen from the prediction.

* :class:`asap.SafeguardedBroyden`: adaptive ASAP's correction and safeguards on the
  diminishing-rigidity Jacobian of the first observation. Both sources are checked
  against one plain reference of the correction (the update rule and its three
  safeguards written out here, on a base Jacobian given as a function), bit for bit,
  and adaptive ASAP against numbers it gave on a recorded run;
* :func:`asap.choose_controller`: the offline law where :func:`asap.predict` says it
  arrives, adaptive ASAP elsewhere.
"""

from __future__ import annotations

import inspect
from dataclasses import replace

import numpy as np
import pytest

import asap
from asap import prediction
from asap.control import (
    AdaptiveASAP,
    DiminishingRigidity,
    OfflineASAP,
    SafeguardedBroyden,
)

N = 14
SERVOED = [4, 9]
RIGS = {11: asap.Rig.both_ends(N), 13: asap.Rig.clamped(N)}
#: the defaults, and tight guards: every step an update, the trust bound and the reset active
TUNINGS = {
    "defaults": {},
    "tight": dict(alpha=1.0, min_step=0.0, trust=0.2, reset=0.2, window=4),
}


def arc(curvature: float = 1.0) -> np.ndarray:
    return asap.arc_rod(N, 1.0, curvature)


def recorded(rest, rig, steps=40):
    """A recorded run: ``(shape, gripper state, error)`` along a smooth path, the error
    jumping up two thirds of the way (a reset under either tuning)."""
    g0 = rig.state(rest)
    phase = np.arange(g0.size, dtype=float).reshape(g0.shape)
    wobble = np.arange(rest.size, dtype=float).reshape(rest.shape)
    for k in range(steps):
        t = k / steps
        state = g0 + 0.03 * t * np.sin(3.0 * t + phase)
        shape = rest + 0.01 * t * np.cos(5.0 * t + wobble)
        e = np.array([1.0 - 0.02 * k + (2.0 if k >= 30 else 0.0), 0.1, 0.0, 0.0])
        yield shape, state, e


class Reference:
    """The guarded Broyden correction written out: ``J = base + C``.

    The operations of adaptive ASAP's observe, error and jacobian, in their order (the
    benchmark's stored runs depend on it), on a base Jacobian ``base(gripper state or
    None)``; ``start(x, state)``, if given, is called at the first observation.
    """

    def __init__(self, rest, rig, servoed, base, start=None, alpha=0.5, min_step=5e-3,
                 trust=1.0, reset=0.5, window=10):  # fmt: skip
        self.rest, self.rig, self.servoed = np.asarray(rest, float), rig, list(servoed)
        self.base, self.start = base, start
        self.alpha, self.min_step, self.trust = alpha, min_step, trust
        self.reset_growth, self.window = reset, window
        lever = float(np.sum(np.hypot(*np.diff(self.rest, axis=0).T)))
        w = np.ones(rig.gripper_dof)
        if rig.law == 13:
            w[2] = lever
        self.metric = np.tile(w, rig.n_grippers)
        self.C = None
        self.anchor = None
        self.errors: list[float] = []
        self.resets = self.updates = 0

    def poses(self, state):
        return state if self.rig.law == 13 else None

    def observe(self, shape, gripper_state):
        x = np.asarray(shape, float)[self.servoed].ravel()
        state = np.array(gripper_state, float).reshape(self.rig.n_grippers, self.rig.gripper_dof)
        g = state.ravel()
        if self.C is None:
            if self.start is not None:
                self.start(x, state)
            self.C = np.zeros_like(self.base(self.poses(state)))
            self.anchor = (x, g)
            return
        dq = g - self.anchor[1]
        if float(np.linalg.norm(dq * self.metric)) < self.min_step:
            return
        dx = x - self.anchor[0]
        J = self.base(self.poses(state)) + self.C
        nq = float(dq @ dq)
        if nq == 0.0:
            return
        C = self.C + self.alpha * np.outer(dx - J @ dq, dq) / nq
        size = float(np.linalg.norm(J - self.C))
        norm = float(np.linalg.norm(C))
        if norm > self.trust * size:
            C *= self.trust * size / norm
        self.C = C
        self.anchor = (x, g)
        self.updates += 1

    def error(self, e):
        self.errors.append(float(np.linalg.norm(e)))
        if len(self.errors) > self.window:
            old = self.errors[-1 - self.window]
            if self.C is not None and self.errors[-1] > (1.0 + self.reset_growth) * old:
                self.C = np.zeros_like(self.C)
                self.errors.clear()
                self.resets += 1

    def jacobian(self, gripper_state):
        J = self.base(gripper_state)
        return J if self.C is None else J + self.C


def offline_reference(rest, rig, **kw) -> Reference:
    """The reference on the offline ASAP Jacobian of eq. (9) (with eq. (12) at the poses)."""
    off = OfflineASAP(rest, rig, SERVOED)
    return Reference(rest, rig, SERVOED, lambda gs: off.jacobian(None, gs), **kw)


def dr_reference(rest, rig, k=5.0, **kw) -> Reference:
    """The reference on diminishing rigidity taken at the first observation and kept."""
    dr = DiminishingRigidity(rest, rig, SERVOED, k)
    J0 = {}

    def start(x, state):
        J0["J"] = dr.jacobian(x.reshape(-1, 2), state if rig.law == 13 else None)

    return Reference(rest, rig, SERVOED, lambda gs: J0["J"], start=start, **kw)


def run_both(src, ref, rest, rig):
    """Feed one recorded run to a source and to the reference; the Jacobians at every step."""
    for shape, state, e in recorded(rest, rig):
        src.observe(shape, state)
        ref.observe(shape, state)
        src.error(e)
        ref.error(e)
        gs = state if rig.law == 13 else None
        yield src.jacobian(None, gs), ref.jacobian(gs), state


# --------------------------------------------------------------------------
# adaptive ASAP is unchanged
# --------------------------------------------------------------------------


@pytest.mark.parametrize("law", [11, 13])
@pytest.mark.parametrize("tuning", list(TUNINGS))
def test_adaptive_asap_is_the_reference_correction_bit_for_bit(law, tuning):
    rest, rig, kw = arc(), RIGS[law], TUNINGS[tuning]
    src, ref = AdaptiveASAP(rest, rig, SERVOED, **kw), offline_reference(rest, rig, **kw)
    for J, Jref, _ in run_both(src, ref, rest, rig):
        assert np.array_equal(J, Jref)
    assert (src.updates, src.resets) == (ref.updates, ref.resets)
    assert src.updates > 5 and src.resets == 1


#: The Jacobian at the end of the recorded run, with the updates and resets on the way, as
#: AdaptiveASAP computed them while it held its correction alone (before SafeguardedBroyden
#: shared it); the stored benchmark runs depend on these operations.
BEFORE = {
    (11, "defaults"): (12, 1, [
        [0.5725375794550258, -0.44634953984121845, 0.06232192141769763, 0.18878586507987988],
        [0.08059971080731948, 0.5491440933381913, -0.242887652317042, 0.30557726150571995],
        [0.1867082893810066, -0.33377185427633893, 0.5698031776917205, 0.1938082145932854],
        [0.007379849877761704, 0.06616377037155974, -0.260792004941958, 0.7692100584557146],
    ]),
    (11, "tight"): (39, 1, [
        [0.6036686755145423, -0.22903816336920482, 0.26601850095659657, 0.19158995185250724],
        [0.10372521516638812, 0.6896981813793898, -0.11412976094040658, 0.3041595446835545],
        [0.189069106456915, -0.24410434009061022, 0.6643374899678397, 0.20629491422044752],
        [0.026769774959177692, 0.19908509419389575, -0.13654653450286647, 0.7705489629772043],
    ]),
    (13, "defaults"): (11, 1, [
        [0.12677317116179201, -0.185713193850577, -0.1368295222568376],
        [0.04045365508215884, 0.29249238333086564, -0.025383554669905616],
        [0.5345785998840158, -0.3901970905260663, -0.09932005466050131],
        [-0.3934894126939912, 0.06751394931039867, -0.5319221847379764],
    ]),
    (13, "tight"): (39, 1, [
        [0.18313561137237894, 0.018869631220731146, 0.02788118178666588],
        [-0.00842149697881811, 0.234390634740116, -0.03929342008603721],
        [0.7020736881299705, -0.07051966023805857, 0.07862976253077339],
        [-0.1541995277316948, 0.6695304860535264, -0.12067022375414338],
    ]),
}  # fmt: skip


@pytest.mark.parametrize("law, tuning", list(BEFORE))
def test_adaptive_asap_gives_the_numbers_it_gave_on_a_recorded_run(law, tuning):
    rest, rig = arc(), RIGS[law]
    src = AdaptiveASAP(rest, rig, SERVOED, **TUNINGS[tuning])
    for shape, state, e in recorded(rest, rig):
        src.observe(shape, state)
        src.error(e)
    updates, resets, J = BEFORE[law, tuning]
    assert (src.updates, src.resets) == (updates, resets)
    np.testing.assert_allclose(src.jacobian(None, state), J, rtol=0, atol=1e-14)


# --------------------------------------------------------------------------
# the guarded Broyden: adaptive ASAP's correction on another starting Jacobian
# --------------------------------------------------------------------------


@pytest.mark.parametrize("law", [11, 13])
@pytest.mark.parametrize("tuning", list(TUNINGS))
def test_the_guarded_broyden_is_the_reference_correction_on_dr_bit_for_bit(law, tuning):
    rest, rig, kw = arc(), RIGS[law], TUNINGS[tuning]
    src = SafeguardedBroyden(rest, rig, SERVOED, k=2.0, **kw)
    ref = dr_reference(rest, rig, k=2.0, **kw)
    for J, Jref, _ in run_both(src, ref, rest, rig):
        assert np.array_equal(J, Jref)
    assert (src.updates, src.resets) == (ref.updates, ref.resets)
    assert src.updates > 5 and src.resets == 1


@pytest.mark.parametrize("tuning", list(TUNINGS))
def test_given_the_same_starting_jacobian_the_two_sources_are_the_same(tuning):
    # law (11): adaptive ASAP's base is the constant J_sg; the guarded Broyden started on it
    rest, rig, kw = arc(), RIGS[11], TUNINGS[tuning]
    adaptive = AdaptiveASAP(rest, rig, SERVOED, **kw)
    guarded = SafeguardedBroyden(rest, rig, SERVOED, **kw)
    J_sg = OfflineASAP(rest, rig, SERVOED).J_sg
    guarded._start = lambda x, state: setattr(guarded, "_J0", J_sg)
    for shape, state, e in recorded(rest, rig):
        for src in (adaptive, guarded):
            src.observe(shape, state)
            src.error(e)
        assert np.array_equal(guarded.jacobian(None, None), adaptive.jacobian(None, None))
    assert (guarded.updates, guarded.resets) == (adaptive.updates, adaptive.resets)


def test_the_parameters_are_adaptive_asaps_with_the_decay_of_broyden():
    def params(cls):
        sig = inspect.signature(cls.__init__).parameters
        return {k: p.default for k, p in sig.items() if k not in ("self", "rest", "rig", "servoed")}

    mine, adaptive, broyden = (params(c) for c in (SafeguardedBroyden, AdaptiveASAP, asap.Broyden))
    assert mine == {"k": broyden["k"], **adaptive}
    src = SafeguardedBroyden(arc(), RIGS[11], SERVOED, k=2.0)
    assert src.start.k == 2.0 and isinstance(src.start, DiminishingRigidity)
    assert (src.alpha, src.min_step, src.trust, src.reset_growth, src.window) == (
        0.5, 5e-3, 1.0, 0.5, 10,
    )  # fmt: skip
    assert not src.constant and not src.senses_whole_rod


@pytest.mark.parametrize("law", [11, 13])
def test_it_starts_as_diminishing_rigidity_frozen_at_the_first_observation(law):
    rest, rig = arc(), RIGS[law]
    src = SafeguardedBroyden(rest, rig, SERVOED)
    dr = DiminishingRigidity(rest, rig, SERVOED)
    g0 = rig.state(rest)
    poses = g0 if law == 13 else None
    q = rest[SERVOED] + 0.01
    # before any observation: diminishing rigidity where it is asked
    assert np.array_equal(src.jacobian(q, poses), dr.jacobian(q, poses))
    src.observe(rest, g0)  # the first observation sets J0, and no update
    J0 = dr.jacobian(rest[SERVOED], poses)
    assert src.updates == 0
    later = g0 + 0.2 if law == 13 else None
    assert np.array_equal(src.jacobian(q, later), J0)  # frozen: neither q nor the poses move it
    if law == 13:
        assert not np.allclose(dr.jacobian(q, later), J0)


def moved(rest, dx):
    q = rest.copy()
    q[SERVOED] += np.asarray(dx).reshape(-1, 2)
    return q


def test_no_update_below_the_minimum_motion():
    rest, rig = arc(), RIGS[11]
    g0 = rig.state(rest)
    src = SafeguardedBroyden(rest, rig, SERVOED, alpha=1.0, min_step=0.01, trust=1e6)
    src.observe(rest, g0)
    J0 = src.jacobian(None, None).copy()
    small = np.array([0.003, 0.0, 0.0, 0.004])  # 5 mm < 10 mm
    src.observe(moved(rest, [0.001, 0, 0, 0]), g0 + small.reshape(2, 2))
    assert src.updates == 0 and np.array_equal(src.jacobian(None, None), J0)
    # measured from the last update's baseline: 15 mm in all, and the secant is met
    dq = np.array([0.009, 0.0, 0.0, 0.012])
    dx = np.array([0.002, 0.001, 0.0, 0.003])
    src.observe(moved(rest, dx), g0 + dq.reshape(2, 2))
    assert src.updates == 1
    assert np.allclose(src.jacobian(None, None) @ dq, dx, atol=1e-14)
    assert np.allclose(src.jacobian(None, None), J0 + np.outer(dx - J0 @ dq, dq) / (dq @ dq))


@pytest.mark.parametrize("law", [11, 13])
def test_the_trust_bound_holds_at_every_step(law):
    rest, rig = arc(), RIGS[law]
    src = SafeguardedBroyden(rest, rig, SERVOED, alpha=1.0, min_step=0.0, trust=0.2)
    bounded = 0
    for shape, state, _ in recorded(rest, rig):
        src.observe(shape, state)
        J0 = src._J0
        C = src.jacobian(None, state if law == 13 else None) - J0
        assert np.linalg.norm(C) <= 0.2 * np.linalg.norm(J0) * (1 + 1e-12)
        bounded += np.isclose(np.linalg.norm(C), 0.2 * np.linalg.norm(J0), rtol=1e-12)
    assert bounded > 10  # the bound was reached and held, not merely never approached


@pytest.mark.parametrize("law", [11, 13])
def test_a_growing_error_resets_to_the_starting_jacobian(law):
    rest, rig = arc(), RIGS[law]
    g0 = rig.state(rest)
    src = SafeguardedBroyden(rest, rig, SERVOED, alpha=1.0, trust=1e6, reset=0.5, window=3)
    src.observe(rest, g0)
    J0 = src._J0.copy()
    g1 = g0 + 0.02
    src.observe(moved(rest, [0.01, 0, 0, 0.01]), g1)
    poses = g1 if law == 13 else None
    assert src.updates == 1 and not np.allclose(src.jacobian(None, poses), J0)
    for e in (1.0, 1.1, 1.2, 1.4):  # 40 % over 3 steps: kept
        src.error(np.array([e, 0.0]))
    assert src.resets == 0
    src.error(np.array([1.7, 0.0]))  # 1.7 / 1.1: more than 50 %
    assert src.resets == 1
    # back to the diminishing-rigidity Jacobian of the first observation (not of the poses now)
    assert np.array_equal(src.jacobian(None, poses), J0)


@pytest.mark.parametrize(
    "kwargs, word",
    [
        ({"alpha": 0.0}, "alpha"),
        ({"alpha": 1.5}, "alpha must be in \\(0, 1\\]"),
        ({"min_step": -1e-3}, "min_step"),
        ({"trust": 0.0}, "trust"),
        ({"reset": -0.1}, "reset"),
        ({"window": 0}, "window"),
        ({"k": -1.0}, "rigidity decay k"),
    ],
)
def test_the_guarded_broyden_refuses_bad_parameters(kwargs, word):
    with pytest.raises(ValueError, match=word):
        SafeguardedBroyden(arc(), RIGS[11], SERVOED, **kwargs)


def test_the_guarded_broyden_refuses_bad_arrays():
    rest, rig = arc(), RIGS[11]
    with pytest.raises(ValueError, match="rig must be an asap.Rig"):
        SafeguardedBroyden(rest, "both ends", SERVOED)
    src = SafeguardedBroyden(rest, rig, SERVOED)
    with pytest.raises(ValueError, match="needs the grippers' state"):
        src.observe(rest, None)
    with pytest.raises(ValueError, match=f"shape must hold {N} points"):
        src.observe(rest[:-1], rig.state(rest))
    src.window = 3  # read as it runs, checked when set
    with pytest.raises(ValueError, match="window"):
        src.window = 0


def test_the_registry_builds_it_after_the_seven():
    assert asap.CONTROLLERS[:7] == (
        "asap", "arap-rest", "asap-adaptive", "dr", "broyden", "arap", "oracle",
    )  # fmt: skip
    assert "broyden-safe" in asap.CONTROLLERS[7:]
    assert asap.control.registry.SOURCES["broyden-safe"] is SafeguardedBroyden
    rest, rig = arc(), RIGS[13]
    ctrl = asap.make_controller(
        "broyden-safe", rest, SERVOED, rig, gain=0.5, k=2.0, alpha=0.3, min_step=0.01,
        trust=0.5, reset=0.3, window=5,
    )  # fmt: skip
    src = ctrl.source
    assert type(src) is SafeguardedBroyden and isinstance(src, asap.JacobianSource)
    assert (src.start.k, src.alpha, src.min_step, src.trust, src.reset_growth, src.window) == (
        2.0, 0.3, 0.01, 0.5, 0.3, 5,
    )  # fmt: skip
    ctrl.observe(rest, rig.state(rest))
    v = ctrl.velocity(rest[SERVOED] + 0.01, rest[SERVOED], rig.state(rest))
    assert v.shape == (1, 3) and np.all(np.isfinite(v))
    with pytest.raises(ValueError, match="unknown option eps"):
        asap.make_controller("broyden-safe", rest, SERVOED, rig, eps=1e-6)


# --------------------------------------------------------------------------
# the controller chosen from the prediction
# --------------------------------------------------------------------------

M = 20
STRAIGHT = asap.straight_rod(M, 1.0)
ENDS = asap.Rig.both_ends(M)


def reachable_by_the_grippers(rest, rig, shift, servoed, plant, moves=10):
    """Targets a rod reaches: its grippers moved from rest in ``moves`` steps by ``shift``."""
    start = rig.state(rest)
    for s in np.linspace(0.0, 1.0, moves + 1)[1:]:
        q = plant.equilibrium(rig.positions(start + s * np.asarray(shift), rest))
    return q[servoed].copy()


def easy_task():
    rod = asap.ElasticRod(STRAIGHT, ENDS, EA=4e5)
    sv = [6, 13]
    return sv, reachable_by_the_grippers(STRAIGHT, ENDS, [[0.0, 0.05], [-0.03, -0.04]], sv, rod)


def pinched_ring():
    # two position grippers pinching a ring: the points half-way between them move the other
    # way than the ASAP model believes; the robot's strain limit stops the offline law
    n = 40
    ring, rig = asap.ring_rod(n, 1.0), asap.Rig.ring(n, 2)
    rod = asap.ElasticRod(ring, rig, EA=4e5)
    sv = [10, 30]
    return ring, rig, sv, reachable_by_the_grippers(ring, rig, -0.05 * rig.state(ring), sv, rod)


def test_an_easy_reachable_task_gets_the_offline_law():
    sv, targets = easy_task()
    ctrl, p = asap.choose_controller(STRAIGHT, ENDS, sv, targets, gain=0.8)
    assert p.arrives is True and p.reason == "arrives"
    assert type(ctrl) is asap.ShapeController and type(ctrl.source) is OfflineASAP
    assert ctrl.source.constant
    # the paper's controller, as asap.make_controller("asap", ...) builds it
    paper = asap.make_controller("asap", STRAIGHT, sv, ENDS, gain=0.8)
    assert np.array_equal(ctrl.J_sg, paper.J_sg) and np.array_equal(ctrl.gain, paper.gain)
    q = STRAIGHT[sv] + 0.01
    assert np.array_equal(ctrl.velocity(q, targets), paper.velocity(q, targets))


def test_where_the_offline_law_is_predicted_to_fail_adaptive_asap_is_chosen():
    ring, rig, sv, targets = pinched_ring()
    ctrl, p = asap.choose_controller(ring, rig, sv, targets, alpha=0.3, window=6)
    assert p.arrives is False and p.reason == "strain"
    assert type(ctrl.source) is AdaptiveASAP
    assert (ctrl.source.alpha, ctrl.source.window) == (0.3, 6)
    assert ctrl.source.min_step == 5e-3  # the others at adaptive ASAP's defaults
    # the same prediction as asap.predict's
    again = asap.predict(ring, rig, sv, targets)
    assert (again.arrives, again.reason, again.final_error) == (p.arrives, p.reason, p.final_error)


def test_an_undecided_prediction_gets_adaptive_asap(monkeypatch):
    sv, targets = easy_task()
    real = prediction.predict

    def undecided(*args, **kwargs):
        return replace(real(*args, **kwargs), arrives=None, reason="undecided", score=0.0)

    monkeypatch.setattr(prediction, "predict", undecided)
    ctrl, p = asap.choose_controller(STRAIGHT, ENDS, sv, targets)
    assert p.arrives is None and type(ctrl.source) is AdaptiveASAP


@pytest.mark.parametrize(
    "change, word",
    [
        ({"rig": "both ends"}, "rig must be an asap.Rig"),
        ({"servoed": [0]}, "servoed"),
        ({"targets": [[0.5, 0.05]]}, "targets"),
        ({"gain": -1.0}, "gain"),
        ({"feature": "curvature"}, "feature"),
        ({"model": "rubber"}, "unknown model kind"),
        ({"settings": {"dt": 0.1}}, "settings must be an asap.LoopSettings"),
        ({"alpha": 2.0}, "alpha must be in \\(0, 1\\]"),
        ({"window": 0}, "window"),
        ({"eps": 1e-6}, "unknown option eps"),
        ({"k": 2.0}, "unknown option k"),
        ({"damping": 0.1}, "does not take the law's damping"),
        ({"max_speed": 0.1}, "does not take the law's max_speed"),
    ],
)
def test_bad_input_is_refused(change, word):
    sv, targets = easy_task()
    args = {"rest": STRAIGHT, "rig": ENDS, "servoed": sv, "targets": targets, **change}
    with pytest.raises(ValueError, match=word):
        asap.choose_controller(**args)


def test_a_plant_is_refused_as_the_model_and_nothing_runs_before_the_options_are_checked(
    monkeypatch,
):
    sv, targets = easy_task()
    with pytest.raises(ValueError, match="never takes the rod itself"):
        asap.choose_controller(STRAIGHT, ENDS, sv, targets, model=asap.ElasticRod(STRAIGHT, ENDS))

    def never(*args, **kwargs):
        raise AssertionError("the prediction ran before the options were checked")

    monkeypatch.setattr(prediction, "predict", never)
    for bad in ({"alpha": 0.0}, {"trust": -1.0}, {"plant": None}, {"weights": None}):
        with pytest.raises(ValueError):
            asap.choose_controller(STRAIGHT, ENDS, sv, targets, **bad)


def test_the_signature_takes_the_task_and_no_rod():
    params = inspect.signature(asap.choose_controller).parameters
    assert list(params)[:4] == ["rest", "rig", "servoed", "targets"]
    assert not {"plant", "rod"} & set(params)
    assert "choose_controller" in asap.__all__ and "choose_controller" in prediction.__all__
