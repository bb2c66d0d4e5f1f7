"""The error vocabulary: every planner exception is a PlannerError with a code of ErrorCode,
and the codes are their strings on the wire."""

from __future__ import annotations

import importlib
import json
import pkgutil

import pytest

import planner
import service
from planner.errors import REPLY_CODES, ErrorCode, PlannerError


def _all_subclasses(cls: type) -> set[type]:
    out = set()
    for sub in cls.__subclasses__():
        out |= {sub} | _all_subclasses(sub)
    return out


def _import_everything() -> None:
    for package in (planner, service):
        for info in pkgutil.walk_packages(package.__path__, package.__name__ + "."):
            if info.name.endswith("__main__"):
                continue
            try:
                importlib.import_module(info.name)
            except ImportError as exc:  # an optional extra (plots, viewer) not installed
                if exc.name is None or exc.name.split(".")[0] in ("planner", "service"):
                    raise


def test_every_planner_error_has_a_code_of_the_vocabulary():
    _import_everything()
    subclasses = _all_subclasses(PlannerError)
    assert len(subclasses) > 10
    assert {cls.__name__: cls.code for cls in subclasses if not isinstance(cls.code, ErrorCode)} == {}


def test_a_code_outside_the_vocabulary_fails_on_definition():
    with pytest.raises(ValueError, match="unplanned"):
        type("Odd", (PlannerError,), {"code": "unplanned"})


@pytest.mark.parametrize("module, name, base", [
    ("planner.optimization.ruckig_guess", "NoRuckigMotion", RuntimeError),
    ("planner.profiles.readback", "PlanFormatError", ValueError),
    ("planner.casadi_tools", "NotCompiled", RuntimeError),
])
def test_the_former_outsiders_keep_their_bases(module, name, base):
    cls = getattr(importlib.import_module(module), name)
    assert issubclass(cls, PlannerError) and issubclass(cls, base)


def test_codes_are_their_strings():
    assert ErrorCode.BUSY == "busy" and f"{ErrorCode.BUSY}" == "busy"
    assert json.dumps({"code": ErrorCode.INVALID_REQUEST}) == '{"code": "invalid_request"}'
    assert REPLY_CODES == ("invalid_request", "infeasible", "timeout", "busy", "internal")
