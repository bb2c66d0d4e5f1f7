"""The import contract of the package: layers import only downwards, and nobody imports
another module's private names.

Every module of ``planner/`` and ``service/`` is read with :mod:`ast` (nothing is imported,
so the test is fast and sees lazy imports inside functions and ``TYPE_CHECKING`` blocks too).
The layer map below is the one of the "Architecture" section of ``docs/README.md``; a module
belongs to the layer of its longest prefix in it.
"""

from __future__ import annotations

import ast
from collections.abc import Iterator
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: the layers, lowest first; a module may import its own layer and the layers below it
LAYERS: tuple[tuple[str, tuple[str, ...]], ...] = (
    # the robot description, the ground it walks on, the error vocabulary and the numeric
    # tools everything uses
    ("model", ("planner", "planner.model", "planner.errors", "planner.rotations", "planner.casadi_tools",
               "planner.compile_mode", "planner._data", "planner.terrain", "planner.polygons", "planner.schema",
               "planner.model_types")),
    ("kinematics", ("planner.kinematics",)),
    ("dynamics", ("planner.dynamics",)),
    ("stability", ("planner.stability",)),
    # states, segments, the timeline and the dense samples every stage hands on
    ("trajectory", ("planner.trajectory",)),
    ("optimization", ("planner.optimization",)),
    # above the optimizer, not beside it: the optimizer never imports timing
    ("timing", ("planner.timing",)),
    # the dense check, above what it judges: the optimizer and the time laws are handed it
    # (planner.trajectory.verification.DenseCheck) and never import it
    ("checks", ("planner.checks",)),
    # the independent Pinocchio model
    ("verification", ("planner.verification",)),
    ("profiles", ("planner.profiles",)),
    # the 3-D replay and the optional output files that include it; below the entry points
    # because `centaurob request` writes them
    ("viewer", ("planner.viewer", "planner.profiles.outputs")),
    ("api", ("planner.api", "planner.requests", "planner.request_json")),
    # the command line (each package's subcommands) and the zenoh service
    ("entry points", ("planner.cli", "planner.profiles.cli", "planner.viewer.cli", "service")),
    # design studies of the model, reached only through their own subcommand
    ("analysis", ("planner.analysis",)),
)

#: ``(importer, imported) -> why``: imports that break the contract and are not fixed yet.
#: Each entry must still be needed (a stale one fails), so the list can only shrink.
ALLOWED: dict[tuple[str, str], str] = {}


def _modules() -> dict[str, Path]:
    """Dotted name -> file of every module of ``planner`` and ``service``."""
    out = {}
    for package in ("planner", "service"):
        for path in sorted((ROOT / package).rglob("*.py")):
            parts = list(path.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            out[".".join(parts)] = path
    return out


MODULES = _modules()


def layer_of(module: str) -> int | None:
    """Index into :data:`LAYERS` of a module (its longest prefix), or None outside the map.

    ``planner`` itself (its ``__init__``) is a prefix of nothing: a new subpackage is outside
    the map until it is placed.
    """
    best, length = None, -1
    for rank, (_, prefixes) in enumerate(LAYERS):
        for prefix in prefixes:
            below = prefix != "planner" and module.startswith(prefix + ".")
            if (module == prefix or below) and len(prefix) > length:
                best, length = rank, len(prefix)
    return best


def imports(module: str, path: Path | None = None) -> Iterator[tuple[str, str | None, int]]:
    """``(imported module, imported name or None, line)`` of every import of ``module`` (read
    from ``path``, by default its file) that names a module of the package (``from a import
    b`` with ``a.b`` a module yields ``a.b``)."""
    path = path or MODULES[module]
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.split(".")[0] in ("planner", "service"):
                    yield alias.name, None, node.lineno
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(parts + ([node.module] if node.module else []))
            if base.split(".")[0] not in ("planner", "service"):
                continue
            for alias in node.names:
                sub = f"{base}.{alias.name}"
                yield (sub, None, node.lineno) if sub in MODULES else (base, alias.name, node.lineno)


def problems(module: str, path: Path | None = None) -> tuple[list[tuple[str, str, str]], list[str]]:
    """The upward imports ``(importer, imported, text)`` and the private-name imports (texts)
    of one module."""
    upward, private = [], []
    low = layer_of(module)
    for target, name, line in imports(module, path):
        high = layer_of(target)
        if low is not None and high is not None and high > low:
            upward.append((module, target, f"{module}:{line} ({LAYERS[low][0]}) imports {target} ({LAYERS[high][0]})"))
        if name is not None and name.startswith("_") and not name.startswith("__"):
            private.append(f"{module}:{line} imports the private {target}.{name}")
    return upward, private


def _violations() -> tuple[list[tuple[str, str, str]], list[str]]:
    """:func:`problems` of every module."""
    upward, private = [], []
    for module in MODULES:
        up, priv = problems(module)
        upward += up
        private += priv
    return upward, private


def test_every_module_has_a_layer():
    """A new package or module is placed in the map (else the contract would not see it)."""
    assert [m for m in MODULES if layer_of(m) is None] == []


def test_no_layer_imports_a_higher_one():
    upward, _ = _violations()
    assert [text for importer, target, text in upward if (importer, target) not in ALLOWED] == []


def test_allowed_exceptions_are_still_needed():
    """The allow-list only shrinks: an entry whose import is gone must be removed."""
    upward, _ = _violations()
    assert set(ALLOWED) - {(importer, target) for importer, target, _ in upward} == set()


def test_no_module_imports_private_names():
    _, private = _violations()
    assert private == []


@pytest.mark.parametrize("layer", ["trajectory", "model"])
def test_core_layers_import_nothing_above(layer):
    """The trajectory layer (and the model below it) is the ground the rest stands on."""
    rank = next(i for i, (name, _) in enumerate(LAYERS) if name == layer)
    bad = [(m, t) for m in MODULES if layer_of(m) == rank for t, _, _ in imports(m) if (layer_of(t) or 0) > rank]
    assert bad == []


def test_the_checks_share_no_code_with_the_optimizer_or_the_time_laws():
    """The dense check judges the optimizer's and the time laws' motions: it imports neither
    (their records and the grid rule are in the trajectory layer below both)."""
    rank = next(i for i, (name, _) in enumerate(LAYERS) if name == "checks")
    assert [m for m in MODULES if layer_of(m) == rank] != []
    judged = {"planner.optimization", "planner.timing"}
    bad = [(m, t) for m in MODULES if layer_of(m) == rank for t, _, _ in imports(m)
           if any(t == j or t.startswith(j + ".") for j in judged)]
    assert bad == []


def test_the_checker_sees_a_planted_violation(tmp_path):
    """The checker itself, on a kinematics module that reaches up and into a private name."""
    planted = tmp_path / "planted.py"
    planted.write_text("from planner.kinematics.robot import RobotKinematics\n"
                       "def f():\n    from planner.api import Planner\n"
                       "from planner.optimization.transcription import _gap\n")
    upward, private = problems("planner.kinematics.planted", planted)
    assert sorted((text.split(" ")[0], target) for _, target, text in upward) == [
        ("planner.kinematics.planted:3", "planner.api"),
        ("planner.kinematics.planted:4", "planner.optimization.transcription")]
    assert private == ["planner.kinematics.planted:4 imports the private planner.optimization.transcription._gap"]


#: longest module of the package [lines]: one job per module
MAX_MODULE_LINES = 500


def test_every_module_is_short():
    long = {m: n for m, p in MODULES.items() if (n := len(p.read_text().splitlines())) >= MAX_MODULE_LINES}
    assert long == {}
