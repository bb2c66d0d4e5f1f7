"""The examples in the docstrings run (and hold): one doctest run per module that has any."""

from __future__ import annotations

import doctest
import importlib

import pytest

MODULES = ["planner.api", "planner.optimization.planner", "planner.optimization.bounded", "planner.optimization.layout",
           "planner.analysis.progress", "planner.trajectory.verification", "planner.checks.findings",
           "planner.checks.motion", "planner.checks.standing", "planner.schema", "service.logs", "service.wire", "service.fanout_instances"]


@pytest.mark.parametrize("name", MODULES)
def test_the_docstring_examples_hold(name):
    module = importlib.import_module(name)
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert result.attempted > 0, f"{name} has no example"
    assert result.failed == 0, f"{name}: {result.failed} of {result.attempted} examples failed"


def test_no_example_is_skipped():
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    skipped = [str(p.relative_to(root)) for d in ("planner", "service") for p in (root / d).rglob("*.py")
               if "doctest: +SKIP" in p.read_text()]
    assert skipped == []
    # every module with an example is in MODULES
    with_examples = {".".join(p.relative_to(root).with_suffix("").parts) for d in ("planner", "service")
                     for p in (root / d).rglob("*.py") if "\n>>> " in p.read_text() or "    >>> " in p.read_text()}
    assert with_examples <= set(MODULES), with_examples - set(MODULES)
