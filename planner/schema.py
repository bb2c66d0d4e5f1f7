"""The step request's schema, once: one typed dataclass per kind (contract ``centaurob.step-request/1``).

Each kind is a frozen dataclass whose ``kind`` is a ``Literal``; its fields are the fields
that apply to that kind, those without a default are required, and each field's unit and
meaning sit in its metadata (:data:`FIELD_DOCS`). Everything else reads them from here:

- request validation (:mod:`planner.requests`): which fields apply to a kind, which it needs;
- the step kinds' phases (:func:`planner.optimization.phases.phases_for`) and the step
  planner (:meth:`planner.optimization.planner.StepPlanner.plan`): the same check of the
  fields they are given (:func:`check_fields`);
- the command line's flags (``centaurob request step``, :func:`cli_flags`).

The fields common to every kind (``id``, ``start``, ``rate_hz``, ``options``, ``terrain``)
are the request's envelope, validated by :mod:`planner.requests`; they are not here.

>>> kind_fields("straight")
('duration', 'hip_height', 'lead_foot', 'length')
>>> required_fields("turn"), required_fields("walk")
(('angle',), ())
>>> StepRequest.from_fields({"kind": "side", "length": 0.2, "lead_foot": 2, "rate_hz": 100.0})
SideStep(duration=None, hip_height=None, lead_foot=2, length=0.2)
>>> check_fields("turn", {"length": 0.3})
('length', "does not apply to kind 'turn' (its fields: ['angle', 'duration', 'hip_height', 'lead_foot'])")
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any, ClassVar, Literal, get_args

__all__ = ["StepKind", "STEP_KINDS", "FIELD_DOCS", "StepRequest", "WalkStep", "StraightStep", "SideStep", "TurnStep",
           "SwingStep", "ShiftStep", "StandStep", "StopStep", "CustomStep", "STEP_TYPES", "kind_fields",
           "required_fields", "field_kinds", "check_fields", "cli_flags"]

#: the step kinds of the contract
StepKind = Literal["walk", "straight", "side", "turn", "swing", "shift", "stand", "stop", "custom"]
STEP_KINDS: tuple[StepKind, ...] = get_args(StepKind)

#: each kind field's unit (empty: none) and meaning
FIELD_DOCS: dict[str, tuple[str, str]] = {
    "length": ("m", "step length along hip x (straight) or hip y (side; negative = right)"),
    "angle": ("rad", "turn about the vertical (positive = left)"),
    "distance": ("m", "distance along hip x (negative = backward)"),
    "lateral": ("m", "distance along hip y (negative = right)"),
    "step_length": ("m", "longest foot displacement per swing"),
    "target": ("", "the target poses (swing: foot and pose; shift, stand: hip; custom: phases)"),
    "duration": ("s", "the step's duration (default: the shortest that meets every limit)"),
    "hip_height": ("m", "hip height above the feet's ground"),
    "lead_foot": ("", "the foot that moves first, 1 or 2"),
}


def _field(name: str, required: bool = False) -> Any:
    """A kind's field ``name`` with its :data:`FIELD_DOCS` metadata; None by default unless
    ``required``."""
    unit, doc = FIELD_DOCS[name]
    meta = {"unit": unit, "doc": doc}
    return field(metadata=meta) if required else field(default=None, metadata=meta)


@dataclass(frozen=True, kw_only=True)
class StepRequest:
    """A step request's kind-specific fields (the base of the kinds' dataclasses)."""

    kind: ClassVar[StepKind]

    @classmethod
    def from_fields(cls, fields: Mapping[str, Any]) -> StepRequest:
        """The typed request of a request dict's ``kind`` and the fields of that kind (the
        envelope's and any others are left out; check them first with :func:`check_fields`)."""
        typ = STEP_TYPES[fields["kind"]]
        names = kind_fields(typ.kind)
        return typ(**{k: fields[k] for k in names if k in fields})

    def fields(self) -> dict[str, Any]:
        """The kind's fields by name, None included."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}


@dataclass(frozen=True, kw_only=True)
class _Timed(StepRequest):
    """The fields of every kind with a duration."""

    duration: float | None = _field("duration")
    hip_height: float | None = _field("hip_height")


@dataclass(frozen=True, kw_only=True)
class _Led(_Timed):
    """The fields of the kinds that move the feet in turn."""

    lead_foot: int | None = _field("lead_foot")


@dataclass(frozen=True, kw_only=True)
class WalkStep(_Led):
    kind: ClassVar[StepKind] = "walk"
    distance: float | None = _field("distance")
    lateral: float | None = _field("lateral")
    angle: float | None = _field("angle")
    step_length: float | None = _field("step_length")


@dataclass(frozen=True, kw_only=True)
class _LengthStep(_Led):
    length: float = _field("length", required=True)


@dataclass(frozen=True, kw_only=True)
class StraightStep(_LengthStep):
    kind: ClassVar[StepKind] = "straight"


@dataclass(frozen=True, kw_only=True)
class SideStep(_LengthStep):
    kind: ClassVar[StepKind] = "side"


@dataclass(frozen=True, kw_only=True)
class TurnStep(_Led):
    kind: ClassVar[StepKind] = "turn"
    angle: float = _field("angle", required=True)


@dataclass(frozen=True, kw_only=True)
class _TargetStep(_Timed):
    target: dict = _field("target", required=True)


@dataclass(frozen=True, kw_only=True)
class SwingStep(_TargetStep):
    kind: ClassVar[StepKind] = "swing"


@dataclass(frozen=True, kw_only=True)
class ShiftStep(_TargetStep):
    kind: ClassVar[StepKind] = "shift"


@dataclass(frozen=True, kw_only=True)
class StandStep(_TargetStep):
    kind: ClassVar[StepKind] = "stand"


@dataclass(frozen=True, kw_only=True)
class StopStep(_Timed):
    kind: ClassVar[StepKind] = "stop"


@dataclass(frozen=True, kw_only=True)
class CustomStep(StepRequest):
    kind: ClassVar[StepKind] = "custom"
    target: dict = _field("target", required=True)
    hip_height: float | None = _field("hip_height")


#: the dataclass of each kind
STEP_TYPES: dict[str, type[StepRequest]] = {t.kind: t for t in (WalkStep, StraightStep, SideStep, TurnStep, SwingStep,
                                                                 ShiftStep, StandStep, StopStep, CustomStep)}
assert tuple(STEP_TYPES) == STEP_KINDS  # (one dataclass per kind, in the contract's order)


def kind_fields(kind: str) -> tuple[str, ...]:
    """The fields that apply to ``kind``, in the dataclass's order."""
    return tuple(f.name for f in dataclasses.fields(STEP_TYPES[kind]))


def required_fields(kind: str) -> tuple[str, ...]:
    """The fields ``kind`` cannot do without."""
    return tuple(f.name for f in dataclasses.fields(STEP_TYPES[kind])
                 if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING)


def field_kinds(name: str) -> tuple[str, ...]:
    """The kinds a field applies to."""
    return tuple(k for k in STEP_KINDS if name in kind_fields(k))


def check_fields(kind: str, given: Mapping[str, Any]) -> tuple[str, str] | None:
    """``(field, what is wrong)`` for the first kind field of ``given`` (those not None) that
    does not apply to ``kind`` or that ``kind`` needs and lacks; None when all is well.
    Names that are no kind's field (the envelope's) are not judged here."""
    if kind not in STEP_TYPES:
        return "kind", f"unknown step kind {str(kind)[:40]!r} (expected one of {list(STEP_KINDS)})"
    allowed = kind_fields(kind)
    every = {n for k in STEP_KINDS for n in kind_fields(k)}
    for name, value in given.items():
        if value is not None and name in every and name not in allowed:
            return name, f"does not apply to kind '{kind}' (its fields: {sorted(allowed)})"
    for name in required_fields(kind):
        if given.get(name) is None:
            return name, f"missing (kind '{kind}' needs '{name}')"
    return None


def cli_flags() -> Iterator[tuple[str, str, type, str]]:
    """``(flag, field, type, help)`` of every kind field but ``target`` (a JSON object on the
    command line, given by its own flag), in :data:`FIELD_DOCS` order."""
    for name, (unit, doc) in FIELD_DOCS.items():
        if name == "target":
            continue
        typ = int if name == "lead_foot" else float
        kinds = ", ".join(field_kinds(name))
        help_ = f"{doc}{f' [{unit}]' if unit else ''}; kinds: {kinds}"
        yield "--" + name.replace("_", "-"), name, typ, help_
