"""Modules that load on first use instead of when imported.

Some dependencies import, at their own import, slow modules for features the planner never
uses: toppra imports ``matplotlib.pyplot`` for its plotting helpers, Pinocchio's viewers
trimesh for one of them. :func:`defer` puts a stand-in in such a module's place: its import
then costs nothing, and the first attribute anyone reads from the stand-in imports the real
module, which replaces it.

(The standard ``importlib.util.LazyLoader`` does not serve here: before Python 3.12 the import
statement itself reads the module's ``__spec__``, which loads it.)
"""

from __future__ import annotations

import importlib
import importlib.machinery
import logging
import sys
import types
from typing import Any

log = logging.getLogger(__name__)


class _Deferred(types.ModuleType):
    """A module's stand-in in ``sys.modules`` until an attribute of it is first read."""

    def __getattr__(self, attr: str) -> Any:
        # Only attributes the stand-in lacks come here, so a plain import never does.
        name = self.__name__
        if sys.modules.get(name) is self:
            del sys.modules[name]
        log.debug("%s: loading it on first use (%s)", name, attr)
        real = importlib.import_module(name)
        # Whoever holds the stand-in (import ... as ...) sees the real module's names too.
        self.__dict__.update({k: v for k, v in vars(real).items() if k != "__name__"})
        return getattr(real, attr)


def defer(name: str) -> None:
    """Make ``import name`` cheap until something reads an attribute of the module.

    Nothing changes if the module is already imported. The stand-in does not check that the
    module exists: a missing one fails on first use instead of at the import.

    Args:
        name: The module's dotted name (its parent packages are imported as usual).
    """
    if name in sys.modules:
        return
    stand_in = _Deferred(name)
    stand_in.__spec__ = importlib.machinery.ModuleSpec(name, None)
    sys.modules[name] = stand_in
