"""planner.deferred: a module imported for a feature never used loads only when it is used."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import pytest

from planner import deferred


def _run(code: str) -> None:
    """Run code in a fresh interpreter (the imports under test happen once a process)."""
    done = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 0, done.stderr


def test_toppra_and_the_viewer_import_without_pyplot_or_trimesh_which_load_on_use() -> None:
    _run("""
        import sys
        import planner.bound, planner.viewer, toppra.algorithm.algorithm as algorithm
        assert "matplotlib.figure" not in sys.modules, "pyplot was loaded"
        assert "trimesh.base" not in sys.modules, "trimesh was loaded"
        # Used, the stand-ins are the real modules: toppra's plotting helper sees pyplot.
        import matplotlib.pyplot
        assert callable(algorithm.plt.subplots)
        assert type(sys.modules["matplotlib.pyplot"]).__name__ == "module"
        import matplotlib.figure
        assert sys.modules["matplotlib.pyplot"].Figure is matplotlib.figure.Figure
        import yourdfpy, trimesh  # yourdfpy reads trimesh's attributes: the real one
        assert hasattr(trimesh, "Trimesh") and "trimesh.base" in sys.modules
    """)


def test_defer_leaves_an_imported_module_alone() -> None:
    before = sys.modules["pytest"]
    deferred.defer("pytest")
    assert sys.modules["pytest"] is before


def test_a_deferred_module_that_does_not_exist_fails_on_first_use() -> None:
    name = "planner_no_such_module_anywhere"
    deferred.defer(name)
    try:
        module = __import__(name)  # the import itself succeeds
        with pytest.raises(ModuleNotFoundError):
            module.anything  # noqa: B018
    finally:
        sys.modules.pop(name, None)
