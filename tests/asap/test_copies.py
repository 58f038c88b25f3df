"""Every public class keeps its invariants through ``copy.copy``, ``copy.deepcopy`` and pickle.

A property test per class: objects drawn by hypothesis (rest shapes, sizes, grasps,
gains, tolerances), copied the three ways, and the copy checked against the
original:

* **read-only stays read-only** (and writeable stays writeable): every array the
  object keeps, down its attributes, has the original's write protection in the
  copy; writing into a read-only one is refused;
* **settings stay applied**: a setting changed before copying (a plant's
  tolerance, a Broyden rate) reads back the same and acts the same; a setting fixed
  at construction is still refused in the copy;
* **the copy behaves as the original**: the same command, equilibrium, matrix or
  table.

A last test checks that every public class of ``asap`` (and the book's Settings,
Task and Result) has its factory here.
"""

from __future__ import annotations

import copy
import dataclasses
import inspect
import pickle
from collections.abc import Callable
from typing import Protocol

import numpy as np
import pytest
import scipy.sparse as sp
from hypothesis import given, settings
from hypothesis import strategies as st

import asap
import asap.control
import asap.features
import asap.grasp
import asap.loop
import asap.plants
import asap.prediction
import asap.validity
from asap._checks import FixedSetting
from asap.plants import MujocoRod
from asapbook import benchmark as B

HOWS = ("copy", "deepcopy", "pickle")


def copied(obj, how: str):
    if how == "copy":
        return copy.copy(obj)
    if how == "deepcopy":
        return copy.deepcopy(obj)
    return pickle.loads(pickle.dumps(obj))


def flags(obj, path: str = "", depth: int = 0, seen: set | None = None) -> dict[str, bool]:
    """``{path: writeable}`` of every array an object keeps, down its attributes."""
    seen = set() if seen is None else seen
    out: dict[str, bool] = {}
    if id(obj) in seen or depth > 5:
        return out
    seen.add(id(obj))
    if isinstance(obj, np.ndarray):
        out[path] = bool(obj.flags.writeable)
    elif sp.issparse(obj):
        out[path + ".data"] = bool(obj.data.flags.writeable)
    elif isinstance(obj, dict):
        for k, v in obj.items():
            out.update(flags(v, f"{path}[{k!r}]", depth + 1, seen))
    elif isinstance(obj, (list, tuple)):
        for k, v in enumerate(obj):
            out.update(flags(v, f"{path}[{k}]", depth + 1, seen))
    elif type(obj).__module__.split(".")[0] in ("asap", "asapbook") and hasattr(obj, "__dict__"):
        for k, v in vars(obj).items():
            out.update(flags(v, f"{path}.{k}", depth + 1, seen))
    return out


def same(a, b) -> bool:
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return np.array_equal(np.asarray(a), np.asarray(b), equal_nan=True)
    if isinstance(a, (list, tuple)):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(same(a[k], b[k]) for k in a)
    return a == b


# ---------------------------------------------------------------------------------------
# what to draw
# ---------------------------------------------------------------------------------------

sizes = st.integers(min_value=8, max_value=16)
turnings = st.sampled_from([0.0, 0.7, -1.5])
gains = st.floats(min_value=0.1, max_value=5.0)


def rest_of(n: int, turning: float):
    return asap.imperfect_rest(asap.arc_rod(n, 1.0, turning))


@dataclasses.dataclass
class Subject:
    """An object to copy, a probe of what it does, and the settings it was given."""

    obj: object
    probe: Callable[[object], object] = lambda o: None
    applied: dict = dataclasses.field(default_factory=dict)  # settings set before copying
    fixed: tuple = ()  # settings a copy must still refuse to change
    shallow_probe: bool = True  # False: a shallow copy shares state the probe advances


def controller(draw_n, turning, gain, name="asap", rig=None, **kw):
    rest = rest_of(draw_n, turning)
    rig = asap.Rig.both_ends(draw_n) if rig is None else rig
    sv = [draw_n // 2]
    if name == "oracle":
        kw["plant"] = asap.ARAPRod(rest, rig)
    ctrl = asap.make_controller(name, rest, sv, rig, gain=gain, **kw)
    state = rig.state(rest)
    ctrl.observe(rest, state)
    poses = state if rig.law == 13 else None
    return ctrl, (lambda c: c.velocity(rest[sv] + 0.01, rest[sv], poses))


def plant_subject(cls, n, turning, **kw):
    rest = rest_of(n, turning)
    rig = asap.Rig.both_ends(n)
    p = cls(rest, rig, **kw)
    goal = rig.positions(rig.state(rest) + [[0.0, 0.0], [-0.05, 0.05]], rest)
    p.equilibrium(rig.positions(rig.state(rest) + [[0.0, 0.0], [-0.02, 0.02]], rest))
    return p, goal


def record(n, turning, gain):
    rest = rest_of(n, turning)
    rig = asap.Rig.both_ends(n)
    ctrl = asap.ShapeController(rest, [n // 2], rig, gain=gain)
    return asap.simulate(ctrl, asap.ARAPRod(rest, rig), rest[[n // 2]] + 0.01, steps=4)


def make(name: str, n: int, turning: float, gain: float) -> Subject:
    """The subject of class ``name``, built from the drawn size, turning and gain."""
    rest = rest_of(n, turning)
    rig, pose = asap.Rig.both_ends(n), asap.Rig.clamped(n)
    sv = [n // 2]
    if name == "ASAPModel":
        return Subject(asap.ASAPModel(rest), lambda m: m.A.toarray())
    if name == "Rig":
        return Subject(pose, lambda r: r.constrained)
    if name == "ShapeController":
        c, probe = controller(n, turning, gain, rig=pose)
        return Subject(c, probe)
    if name == "OfflineStep":
        c, _ = controller(n, turning, gain)
        return Subject(c._step, lambda s: s(rest[sv] + 0.01, rest[sv], None))
    sources = {
        "OfflineASAP": "asap", "RestARAP": "arap-rest", "AdaptiveASAP": "asap-adaptive",
        "DiminishingRigidity": "dr", "Broyden": "broyden", "OnlineARAP": "arap",
        "Oracle": "oracle", "SafeguardedBroyden": "broyden-safe",
    }  # fmt: skip
    if name in sources:
        c, _ = controller(n, turning, gain, sources[name])
        src = c.source
        applied, fixed = {}, ("rig", "servoed")
        if name == "Broyden":
            src.alpha = 0.25
            applied = {"alpha": 0.25}
        if name in ("AdaptiveASAP", "SafeguardedBroyden"):
            src.window = 7
            applied = {"window": 7}
            fixed += ("start",) if name == "SafeguardedBroyden" else ("offline",)
        if name == "Oracle":
            src.eps = 1e-5
            applied = {"eps": 1e-5}
        if name == "DiminishingRigidity":
            fixed = ("k", "rig")
        return Subject(src, lambda s: s.jacobian(rest[sv], rig.state(rest)), applied, fixed)
    if name == "Points":
        f = asap.Points([[0.5, 0.5]], 2)
        return Subject(f, lambda f: f.jacobian(None), fixed=("weights",))
    if name == "Positions":
        return Subject(asap.Positions(2), lambda f: f.size, fixed=("n_servoed",))
    if name == "Pose":
        return Subject(asap.features.Pose(), lambda f: f.jacobian(rest[[3, 4]]))
    plants = {"ASAPRod": {}, "ARAPRod": {"tol": 1e-8}, "ElasticRod": {"tol": 1e-8},
              "MujocoRod": {"tol": 1e-7}}  # fmt: skip
    if name in plants:
        cls = MujocoRod if name == "MujocoRod" else getattr(asap, name)
        p, goal = plant_subject(cls, n, turning)
        for k, v in plants[name].items():
            setattr(p, k, v)
        fixed = ("rest", "closed", "free") + (
            ("EA",) if name in ("ElasticRod", "MujocoRod") else ()
        )
        return Subject(p, lambda q: q.equilibrium(goal), plants[name], fixed)
    if name == "LoopSettings":
        return Subject(asap.LoopSettings(dt=0.1, steps=30, seed=(1, n)), lambda s: s.to_dict())
    if name == "Record":
        return Subject(record(n, turning, gain), lambda r: (r.residual, r.outcome))
    if name == "StagedRecord":
        r = record(n, turning, gain)
        return Subject(asap.concat_records([r, r]), lambda r: r.steps)
    if name == "Sensor":
        s = asap.loop.Sensor(asap.LoopSettings(noise=1e-3, seed=n))
        # a shallow copy shares the noise generator, as a shallow copy of a Generator does
        return Subject(s, lambda s: s.shape([rest]), shallow_probe=False)
    if name == "ModelRod":
        return Subject(asap.ModelRod("elastic", {"EI": gain}), lambda m: m.params)
    if name == "Prediction":
        return Subject(asap.predict(rest, rig, sv, rest[sv] + [[0.0, 0.01]]), lambda p: p.arrives)
    if name == "GraspScore":
        return Subject(asap.grasp.GraspScore(rig, 0.1 * gain, 1e-5, 2e-5), lambda g: g.score)
    if name == "PathReport":
        plant = asap.ARAPRod(rest, rig)
        ctrl = asap.ShapeController(rest, sv, rig)
        start = rig.state(rest)
        rep = asap.path_report(plant, ctrl, start, start + [[0.0, 0.0], [-0.02, 0.02]], points=3)
        return Subject(rep, lambda r: r.worst)
    if name == "SliceReport":
        plant = asap.ARAPRod(rest, rig)
        ctrl = asap.ShapeController(rest, sv, rig)
        target = rest[sv] + [[0.0, 0.01]]
        rep = asap.validity.slice_path(plant, ctrl, target, steps=3)
        return Subject(rep, lambda r: r.reached)
    if name in ("PlantError", "LoopDiverged"):
        return Subject(getattr(asap, name)(f"the rod of {n} nodes"), lambda e: str(e))
    if name == "Settings":
        return Subject(B.Settings(n=n + 30, gain=gain), lambda s: s.to_dict())
    if name == "Task":
        task = B.Task(n, "arap", "line-ends", turning, [10], [0, 39], None, [], [[[0, 0], [0.9, 0]]],
                      [[0.3, 0.01]], "test")  # fmt: skip
        return Subject(task, lambda t: (t.rig, t.rest()))
    if name == "Result":
        res = B.Result(n, "arap", "hard", "dr", "noise", True, 12, 1e-4, 0.2, 0.0, 0.01, 30.0, 2,
                       params={"gain": gain})  # fmt: skip
        return Subject(res, lambda r: dataclasses.asdict(r))
    raise KeyError(name)


#: Every class this test copies (a last test checks that none is missing).
CLASSES = (
    "ASAPModel", "Rig", "ShapeController", "OfflineStep", "OfflineASAP", "RestARAP",
    "AdaptiveASAP", "DiminishingRigidity", "Broyden", "OnlineARAP", "Oracle", "Points",
    "Positions", "Pose", "ASAPRod", "ARAPRod", "ElasticRod", "MujocoRod", "LoopSettings",
    "Record", "StagedRecord", "Sensor", "ModelRod", "Prediction", "GraspScore", "PathReport",
    "SliceReport", "PlantError", "LoopDiverged", "Settings", "Task", "Result",
    "SafeguardedBroyden",
)  # fmt: skip
#: Heavy to build or to run: fewer examples.
HEAVY = {"Prediction", "PathReport", "SliceReport", "MujocoRod", "Oracle", "OnlineARAP"}
#: What keeps an array read-only that its class gives no copy hook, in a file this test
#: does not own: the record's targets (``asap/loop/record.py``, frozen by ``asap.simulate``).


def check_copy(name: str, how: str, n: int, turning: float, gain: float) -> None:
    subject = make(name, n, turning, gain)
    obj = subject.obj
    before = flags(obj)
    c = copied(obj, how)
    assert type(c) is type(obj)
    after = flags(c)
    assert after == before, f"write protection changed in the {how}: " + ", ".join(
        k for k in before if after.get(k) != before[k]
    )
    for path, writeable in before.items():
        if not writeable and path.count(".") == 1 and not path.endswith(".data"):
            arr = getattr(c, path[1:])
            with pytest.raises(ValueError, match="read-only"):
                arr.flat[0] = 0.0
    for k, v in subject.applied.items():
        assert getattr(c, k) == v, f"{k} not kept in the {how}"
    for k in subject.fixed:
        with pytest.raises(FixedSetting):
            setattr(c, k, getattr(c, k))
    if how == "copy" and not subject.shallow_probe:
        return
    expected = subject.probe(obj)
    assert same(subject.probe(c), expected), f"the {how} behaves otherwise"


def _case(name, how):
    return pytest.param(name, how, id=f"{name}-{how}")


@pytest.mark.parametrize("name, how", [_case(c, h) for c in CLASSES for h in HOWS])
def test_a_copy_keeps_the_invariants(name, how):
    runs = 3 if name in HEAVY else 8

    @settings(max_examples=runs)
    @given(n=sizes, turning=turnings, gain=gains)
    def prop(n, turning, gain):
        check_copy(name, how, n, turning, gain)

    prop()


def test_a_deep_copy_of_a_controller_keeps_one_gain_for_both_paths():
    """``gain *= 10`` on a deep copy is refused: the list path and the lean path cannot part."""
    rest = asap.straight_rod(12, 1.0)
    original = asap.ShapeController(rest, [5], asap.Rig.both_ends(12), gain=0.1)
    for ctrl in (copy.deepcopy(original), pickle.loads(pickle.dumps(original))):
        with pytest.raises(ValueError, match="read-only"):
            ctrl.gain[...] *= 10
        fast = ctrl.velocity(rest[[5]] + 0.01, rest[[5]])  # the lean step (float arrays)
        slow = ctrl.velocity((rest[[5]] + 0.01).tolist(), rest[[5]].tolist())  # the list path
        assert np.allclose(fast, slow)
        assert np.array_equal(fast, original.velocity(rest[[5]] + 0.01, rest[[5]]))


def test_a_plants_shape_is_a_read_only_view_and_its_setter_checks():
    plant = asap.ARAPRod(asap.straight_rod(12, 1.0), [0, 11])
    length = plant.length()
    with pytest.raises(ValueError, match="read-only"):
        plant.shape[3] = [5.0, 5.0]
    assert plant.length() == length
    plant.shape = plant.rest * 2.0  # the setter is the way in, checked
    assert plant.length() == pytest.approx(2 * length)
    with pytest.raises(ValueError, match="must hold 12 points"):
        plant.shape = plant.rest[:4]


def _public_classes() -> set[str]:
    modules = (
        asap, asap.control, asap.features, asap.grasp, asap.loop, asap.plants,
        asap.prediction, asap.validity,
    )  # fmt: skip
    found = set()
    for mod in modules:
        for item in getattr(mod, "__all__", ()):
            obj = getattr(mod, item)
            if inspect.isclass(obj) and Protocol not in getattr(obj, "__mro__", ()):
                if getattr(obj, "_is_protocol", False):
                    continue
                found.add(obj.__name__)
    found.add("MujocoRod")
    return found


def test_every_public_class_is_copied_here():
    missing = _public_classes() - set(CLASSES) - {"Feature", "JacobianSource", "Plant"}
    assert not missing, f"no copy test for {sorted(missing)}"
    assert {"Settings", "Task", "Result"} <= set(CLASSES)
