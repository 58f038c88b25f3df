"""The API reference chapter: the package's docstrings as the book documents them.

Four adjustments to autodoc, napoleon and autosummary for the two packages (the
library ``asap`` and the book's own code ``asapbook``):

* **short references**: the docstrings refer to objects by the name they
  have where the docstring is written (``:class:`ASAPRod``` in
  ``asap.plants``, ``:func:`asap.plants.fd_equilibrium_jacobian```), while
  the chapter documents each object once, under its public name (the
  top-level ``asap.ASAPRod``, or ``asapbook.benchmark.replay`` for a name that is
  only in a subpackage). Sphinx looks a short name up in the current module
  only. On a ``missing-reference`` event of the Python domain, documented
  objects whose full name ends with the target's last dotted parts are
  candidates, and the one sharing the longest prefix with the target or with
  the docstring's module and class is linked; two equally good candidates are
  left alone (Sphinx then warns). A built-in type, a private helper or a
  module of the package that is not documented (``:mod:`.data```) is shown
  as its name without a link;
* **re-exported constants**: autodoc documents a module's data only when the
  module's own source has a ``#:`` comment for it; ``asapbook.benchmark``
  re-exports ``K_VALUES`` from ``asapbook.benchmark.run``, where the comment is.
  :class:`CommentedDataDocumenter` takes the comment from there;
* **a colon in a property's first line** is prose, not napoleon's
  ``type: description`` (the package annotates its attributes);
* **summaries**: autosummary cuts a summary at the first full stop, also the
  one of "eq." or "Sect."; these abbreviations are added to the ones it knows.
"""

from __future__ import annotations

import builtins
import importlib
import pkgutil

from sphinx.application import Sphinx
from sphinx.ext import autosummary
from sphinx.ext.autodoc import DataDocumenter, ModuleDocumenter
from sphinx.pycode import ModuleAnalyzer
from sphinx.util.nodes import make_refnode

#: py roles and the object types they may resolve to
ROLE_TYPES = {
    "class": {"class", "exception", "data", "attribute", "function", "property"},
    "exc": {"exception", "class"},
    "func": {"function", "method", "class"},
    "meth": {"method", "function", "property", "classmethod", "staticmethod"},
    "attr": {"attribute", "property", "data"},
    "data": {"data", "attribute"},
    "const": {"data", "attribute"},
    "obj": None,  # anything
}


def _common(a: str, b: str) -> int:
    """Number of leading dotted parts two names share."""
    n = 0
    for x, y in zip(a.split("."), b.split(".")):
        if x != y:
            break
        n += 1
    return n


def resolve(app: Sphinx, env, node, contnode):
    if node.get("refdomain") != "py":
        return None
    role, target = node.get("reftype"), node.get("reftarget", "").lstrip(".~")
    if role == "mod":
        return (
            contnode
            if target.split(".")[0] in ("asap", "asapbook", "") or "." not in target
            else None
        )
    # a type written as a pair, ``(int, int)``, reaches here as ``(int`` and ``int)``
    target = target.strip("()")
    if target.startswith("_") or target in vars(builtins):
        return contnode  # a private helper, or a built-in type: the name, not a link
    if role not in ROLE_TYPES or not target:
        return None
    objects = env.get_domain("py").objects
    allowed = ROLE_TYPES[role]
    parts = target.split(".")
    candidates = []
    for k in range(len(parts)):  # the shortest tail first: ``plants.ASAPRod`` -> ``ASAPRod``
        tail = ".".join(parts[k:])
        found = [
            name
            for name, entry in objects.items()
            if (name == tail or name.endswith("." + tail))
            and (allowed is None or entry.objtype in allowed)
            and not entry.aliased
        ]
        if found:
            candidates = found
            break
    if not candidates:
        return None
    context = ".".join(p for p in (node.get("py:module"), node.get("py:class")) if p)
    scored = sorted(
        ((max(_common(c, target), _common(c, context)), c) for c in candidates), reverse=True
    )
    if len(scored) > 1 and scored[0][0] == scored[1][0]:
        return None  # ambiguous: let Sphinx warn
    name = scored[0][1]
    entry = objects[name]
    return make_refnode(app.builder, node["refdoc"], entry.docname, entry.node_id, contnode, name)


#: ``(name, id(object))`` of every module-level object of the package -> its ``#:`` comment
_COMMENTS: dict[tuple[str, int], list[str]] = {}


def collect_comments(app: Sphinx) -> None:
    """Read the ``#:`` doc-comments of every module of the two packages, where they are written."""
    names = []
    for top in ("asap", "asapbook"):
        package = importlib.import_module(top)
        names += [package.__name__] + [
            m.name for m in pkgutil.walk_packages(package.__path__, package.__name__ + ".")
        ]
    for name in names:
        module = importlib.import_module(name)
        for (scope, attr), lines in ModuleAnalyzer.for_module(name).find_attr_docs().items():
            if scope == "" and hasattr(module, attr):
                _COMMENTS[(attr, id(getattr(module, attr)))] = list(lines)


def keep_commented(app, what, name, obj, skip, options):
    """Document a re-exported constant that has a doc-comment in the module that defines it."""
    if skip and what == "module" and (name, id(obj)) in _COMMENTS:
        return False
    return None


class CommentedDataDocumenter(DataDocumenter):
    """Module data, also a constant a package re-exports from the module that comments it.

    autodoc documents a module's data only if the module's own source has a
    ``#:`` comment for it; ``asapbook.benchmark`` re-exports ``K_VALUES`` from
    ``asapbook.benchmark.run``, where the comment is. This documenter takes the
    comment from there.
    """

    priority = DataDocumenter.priority + 1

    @classmethod
    def can_document_member(cls, member, membername, isattr, parent) -> bool:
        if isinstance(parent, ModuleDocumenter) and (membername, id(member)) in _COMMENTS:
            return True
        return super().can_document_member(member, membername, isattr, parent)

    def get_doc(self):
        comment = _COMMENTS.get((self.objpath[-1], id(self.object)))
        return [comment] if comment else super().get_doc()


def no_inline_type(app, what, name, obj, options, lines):
    """Keep napoleon from reading ``Text: more text`` of a property as ``type: description``.

    The package annotates its attributes; a colon in the first line of their
    docstring is prose. napoleon takes the first line that is not empty as
    ``type: description``, so an empty reST comment is put before it (this
    runs before napoleon).
    """
    if what in ("attribute", "data", "property") and lines and ":" in lines[0]:
        lines[:0] = ["..", ""]


#: abbreviations of the docstrings that do not end a summary sentence
ABBREVIATIONS = ("eq.", "eqs.", "Eq.", "Eqs.", "Sect.", "Fig.", "Figs.", "cf.", "vs.")


def setup(app: Sphinx) -> dict:
    app.setup_extension("sphinx.ext.autodoc")
    app.setup_extension("sphinx.ext.autosummary")
    autosummary.WELL_KNOWN_ABBREVIATIONS = tuple(
        dict.fromkeys((*autosummary.WELL_KNOWN_ABBREVIATIONS, *ABBREVIATIONS))
    )
    app.connect("builder-inited", collect_comments)
    app.connect("autodoc-skip-member", keep_commented)
    app.add_autodocumenter(CommentedDataDocumenter, override=True)
    app.connect("autodoc-process-docstring", no_inline_type, priority=400)
    app.connect("missing-reference", resolve)
    return {"version": "1.0", "parallel_read_safe": True, "parallel_write_safe": True}
