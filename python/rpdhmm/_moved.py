"""Modules and names that moved, kept importable for one release.

``rpdhmm.demonstrator``, ``rpdhmm.experiment``, ``rpdhmm.harness``,
``rpdhmm.baselines``, ``rpdhmm.external``, ``rpdhmm.report`` and
``rpdhmm.figures`` moved into :mod:`rpdhmm.experiments` (the library's own
plots are :mod:`rpdhmm.plotting`); the demonstrator's names left the package
face. Importing an old name still works and warns with a
:class:`DeprecationWarning` that names the new one. Nothing here is imported
by the library: the alias is resolved only when the old name is asked for.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.util
import sys
import warnings
from typing import Any

#: old module -> the module that now holds it
MODULES = {
    "rpdhmm.demonstrator": "rpdhmm.experiments.demonstrator",
    "rpdhmm.experiment": "rpdhmm.experiments.paper",
    "rpdhmm.harness": "rpdhmm.experiments.harness",
    "rpdhmm.baselines": "rpdhmm.experiments.baselines",
    "rpdhmm.external": "rpdhmm.experiments.external",
    "rpdhmm.report": "rpdhmm.experiments.report",
    "rpdhmm.figures": "rpdhmm.experiments.figures",
}

#: old name on the package face -> the module that now holds it
NAMES = {name: "rpdhmm.experiments.demonstrator"
         for name in ("NATURAL_FRAME", "TABLE_I", "VERBS", "Demonstrator", "Experiment",
                      "make_experiment")}


#: the modules whose frames stand between a user's line and the warning
_FORWARDERS = ("rpdhmm", "rpdhmm._moved", "rpdhmm.robot", "importlib")


def _user_frame() -> tuple[int, Any]:
    """The stack level (for :func:`warnings.warn`, counted from the caller of
    :func:`_warn`) of the first frame outside the import machinery and the
    forwarding modules, and that frame: the warning names the user's line."""
    frame, level = sys._getframe(2), 1
    while frame is not None:
        name = frame.f_code.co_filename
        if "importlib" in name and "_bootstrap" in name:
            frame = frame.f_back  # warnings.warn does not count these either
        elif frame.f_globals.get("__name__") in _FORWARDERS:
            frame, level = frame.f_back, level + 1
        else:
            break
    return level, frame


def _warn(old: str, new: str) -> None:
    level, _ = _user_frame()
    warnings.warn(f"{old} moved to {new}; the old name goes in the next release",
                  DeprecationWarning, stacklevel=level + 1)


def _probing() -> bool:
    """True when ``from module import name`` only asks whether the name exists
    (the import machinery asks, then takes it): the warning comes once, when
    the name is taken."""
    frame = sys._getframe(1)
    while frame is not None and frame.f_globals.get("__name__") in _FORWARDERS:
        frame = frame.f_back
    return frame is not None and frame.f_code.co_name == "_handle_fromlist"


def forward(old_module: str, name: str, new_module: str) -> Any:
    """``new_module.name``, asked for as ``old_module.name``: with the
    warning, unless the import machinery is only probing for it."""
    if not _probing():
        _warn(f"{old_module}.{name}", f"{new_module}.{name}")
    return getattr(importlib.import_module(new_module), name)


class _AliasLoader(importlib.abc.Loader):
    """Gives the module that now holds the code under its old name too; the
    module keeps its own ``__spec__`` (the import machinery sets the alias's
    spec on it, and :meth:`exec_module` puts the module's own back)."""

    def __init__(self, target: str) -> None:
        self.target = target
        self._spec = None

    def create_module(self, spec):
        module = importlib.import_module(self.target)
        self._spec = module.__spec__
        return module

    def exec_module(self, module) -> None:
        module.__spec__ = self._spec


class _Finder(importlib.abc.MetaPathFinder):
    def find_spec(self, fullname, path=None, target=None):
        new = MODULES.get(fullname)
        if new is None:
            return None
        _warn(fullname, new)
        return importlib.util.spec_from_loader(fullname, _AliasLoader(new))


def install() -> None:
    """Put the alias finder on ``sys.meta_path`` (once)."""
    if not any(isinstance(f, _Finder) for f in sys.meta_path):
        sys.meta_path.append(_Finder())


def attribute(name: str):
    """The moved object for ``rpdhmm.<name>``, with the warning; AttributeError
    for a name that never was there."""
    if name in NAMES:
        return forward("rpdhmm", name, NAMES[name])
    old = f"rpdhmm.{name}"
    if old in MODULES:
        return importlib.import_module(old)
    raise AttributeError(f"module 'rpdhmm' has no attribute {name!r}")
