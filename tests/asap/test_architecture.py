"""The package's layout keeps its promises: one law, sources that do not inherit from it,
a public API with ``__all__`` everywhere, and no matplotlib behind ``import asap``."""

from __future__ import annotations

import importlib
import inspect
import pkgutil
import subprocess
import sys

import asap
import asap.control as control

PUBLIC_MODULES = sorted(
    m.name
    for m in pkgutil.walk_packages(asap.__path__, "asap.")
    if not any(part.startswith("_") for part in m.name.split("."))
)


def test_import_asap_does_not_import_matplotlib():
    code = "import sys, asap; print('matplotlib' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_the_entry_points_are_importable_from_asap():
    for name in (
        "Rig",
        "ASAPModel",
        "LoopSettings",
        "ElasticRod",
        "make_controller",
        "simulate",
        "Record",
    ):
        assert name in asap.__all__ and hasattr(asap, name)
    assert sorted(asap.__all__) == sorted(set(asap.__all__))


def test_every_public_module_declares_all_and_everything_in_it_exists():
    assert len(PUBLIC_MODULES) > 15
    for name in PUBLIC_MODULES:
        mod = importlib.import_module(name)
        assert hasattr(mod, "__all__"), f"{name} has no __all__"
        for item in mod.__all__:
            assert hasattr(mod, item), f"{name}.__all__ names {item}, which does not exist"


def test_every_public_function_and_class_has_a_docstring():
    missing = []
    for name in PUBLIC_MODULES:
        mod = importlib.import_module(name)
        for item in mod.__all__:
            obj = getattr(mod, item)
            if (inspect.isfunction(obj) or inspect.isclass(obj)) and not inspect.getdoc(obj):
                missing.append(f"{name}.{item}")
    assert not missing, missing


def test_no_controller_inherits_from_another():
    # the law is one class; a Jacobian source is composed with it, never derived from it
    assert control.ShapeController.__bases__ == (object,)
    sources = [
        control.OfflineASAP,
        control.DiminishingRigidity,
        control.Broyden,
        control.OnlineARAP,
        control.Oracle,
        control.RestARAP,
        control.AdaptiveASAP,
        control.SafeguardedBroyden,
    ]
    for cls in sources:
        assert not issubclass(cls, control.ShapeController)
        assert not any(issubclass(cls, other) for other in sources if other is not cls), cls
        assert isinstance(cls, type)


def test_make_controller_composes_the_law_with_a_source():
    rest = asap.straight_rod(12, 1.0)
    rig = asap.Rig.both_ends(12)
    plant = asap.ARAPRod(rest, rig)
    kinds = {
        "asap": control.OfflineASAP,
        "dr": control.DiminishingRigidity,
        "broyden": control.Broyden,
        "arap": control.OnlineARAP,
        "oracle": control.Oracle,
        "broyden-safe": control.SafeguardedBroyden,
    }
    for name, cls in kinds.items():
        options = {"plant": plant} if name == "oracle" else {}
        ctrl = asap.make_controller(name, rest, [4, 8], rig, **options)
        assert type(ctrl) is asap.ShapeController and type(ctrl.source) is cls
        assert isinstance(ctrl.source, control.JacobianSource)


def test_the_cycle_finder_finds_a_cycle():
    from tests.import_graph import cycles

    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert cycles({"a": {"b"}, "b": set()}) == []


def test_the_library_has_no_import_cycle():
    from tests.import_graph import cycles, graph

    g = graph("asap")
    assert len(g) > 25 and "asap.plants.registry" in g["asap.plants"]
    assert cycles(g) == []


def test_the_library_never_imports_the_books_code():
    from tests.import_graph import all_imports

    offenders = {
        m: sorted(t for t in targets if t.split(".")[0] == "asapbook")
        for m, targets in all_imports("asap").items()
    }
    assert {m: t for m, t in offenders.items() if t} == {}
    # and at run time: importing everything of the library loads no module of the book's code
    code = (
        "import sys, pkgutil, importlib, asap\n"
        "for m in pkgutil.walk_packages(asap.__path__, 'asap.'):\n"
        "    importlib.import_module(m.name)\n"
        "print(sorted(m for m in sys.modules if m.split('.')[0] == 'asapbook'))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
