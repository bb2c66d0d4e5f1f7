"""Target figures of a calibration: reading a targets file and measuring a model against it.

A targets file is TOML with one ``[[target]]`` table per published figure::

    [[target]]
    name = "reach_x_constant"          # unique
    figure = "reach"                   # a kind of planner.analysis.calibration.figures
    set = "constant"                   # the kind's fields
    axis = "x"
    frame = "hip"
    value = [-0.852, 0.852]            # one number, or [lo, hi] for a range figure [SI]
    weight = 3.0                       # > 0, default 1
    section = "5.2.4"                  # where the figure is published
    definition = "extreme x of ..."    # what exactly is measured, and the reading chosen

Range figures (``reach``, ``singularity``) take ``[lo, hi]`` and fit both ends; the others
one number. Every key is checked, and errors name the target and the key.

The residual of a figure ``c`` against its target ``t`` is the log-ratio ``ln(c / t)`` when
both have the same sign (a figure 20 % high and one 20 % low weigh about the same, whatever
the figure's size) and ``(c - t) / |t|`` otherwise; a figure the model cannot produce (an
empty workspace, NaN) gets :data:`MISSING_RESIDUAL`. Each is multiplied by the square root of
its weight, so the fit minimises the weighted sum of squares.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from planner.analysis.calibration.figures import FigureEvaluator, check_field, figure_fields
from planner.errors import PlannerError

__all__ = ["Target", "TargetError", "load_targets", "loads_targets", "residual", "Measurement",
           "measure", "MISSING_RESIDUAL", "RANGE_KINDS"]

#: Residual of a figure that does not exist for a model.
MISSING_RESIDUAL = 5.0
#: Kinds whose value is a ``[lo, hi]`` range.
RANGE_KINDS = ("reach", "singularity")
_KEYS = ("name", "figure", "value", "weight", "section", "definition")


class TargetError(PlannerError, ValueError):
    """A targets file that cannot be used; the message names the target and the key."""


@dataclass(frozen=True)
class Target:
    """One published figure.

    Attributes
    ----------
    name
        Unique name.
    figure
        Kind of figure (:data:`planner.analysis.calibration.figures.FIGURE_KINDS`).
    fields
        The kind's fields (e.g. ``{"set": "constant", "axis": "x", "frame": "hip"}``).
    value
        ``(lo, hi)`` for range figures, ``(value,)`` otherwise [SI].
    weight
        Weight of its squared residuals [-].
    section
        Where the figure is published.
    definition
        What exactly is measured.
    """

    name: str
    figure: str
    fields: dict[str, Any] = field(hash=False)
    value: tuple[float, ...]
    weight: float = 1.0
    section: str = ""
    definition: str = ""

    @property
    def labels(self) -> tuple[str, ...]:
        """One label per fitted number (``name.lo`` and ``name.hi`` for a range)."""
        return (f"{self.name}.lo", f"{self.name}.hi") if len(self.value) == 2 else (self.name,)


def _number(v: Any, where: str) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise TargetError(f"{where}: expected a finite number, got {v!r}")
    return float(v)


def _target(table: Any, index: int) -> Target:
    if not isinstance(table, dict):
        raise TargetError(f"target[{index}]: expected a table")
    name = table.get("name")
    if not isinstance(name, str) or not name.strip():
        raise TargetError(f"target[{index}].name: expected a non-empty string")
    where = f"target {name!r}"
    kind = table.get("figure")
    try:
        names = figure_fields(kind)
    except ValueError as exc:
        raise TargetError(f"{where}.figure: {exc}") from None
    fields = {}
    for key in names:
        if key not in table:
            raise TargetError(f"{where}.{key}: missing (figure {kind!r} needs {', '.join(names)})")
        try:
            fields[key] = check_field(kind, key, table[key])
        except ValueError as exc:
            raise TargetError(f"{where}.{key}: {exc}") from None
    extra = sorted(set(table) - set(_KEYS) - set(names))
    if extra:
        raise TargetError(f"{where}.{extra[0]}: unknown key")
    raw = table.get("value")
    if kind in RANGE_KINDS:
        if not isinstance(raw, list) or len(raw) != 2:
            raise TargetError(f"{where}.value: figure {kind!r} needs [lo, hi]")
        value = tuple(_number(v, f"{where}.value") for v in raw)
        if not value[0] <= value[1]:
            raise TargetError(f"{where}.value: lo {value[0]} above hi {value[1]}")
    else:
        value = (_number(raw, f"{where}.value"),)
    weight = _number(table.get("weight", 1.0), f"{where}.weight")
    if not weight > 0:
        raise TargetError(f"{where}.weight: must be > 0, got {weight}")
    for key in ("section", "definition"):
        if not isinstance(table.get(key, ""), str):
            raise TargetError(f"{where}.{key}: expected a string")
    return Target(name=name, figure=kind, fields=fields, value=value, weight=weight,
                  section=table.get("section", ""), definition=table.get("definition", "").strip())


def loads_targets(text: str, source: str = "<targets>") -> list[Target]:
    """Targets from TOML text; raises :class:`TargetError` naming the target and key."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise TargetError(f"{source}: not valid TOML ({exc})") from None
    tables = data.get("target")
    if not isinstance(tables, list) or not tables:
        raise TargetError(f"{source}: needs at least one [[target]] table")
    extra = sorted(set(data) - {"target", "title", "notes"})
    if extra:
        raise TargetError(f"{source}: unknown top-level key {extra[0]!r}")
    targets = [_target(t, i) for i, t in enumerate(tables)]
    seen: set[str] = set()
    for t in targets:
        if t.name in seen:
            raise TargetError(f"target {t.name!r}: name given twice")
        seen.add(t.name)
    return targets


def load_targets(path: str | Path) -> list[Target]:
    """Targets from a TOML file (see the module docstring)."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise TargetError(f"{p}: cannot read ({exc})") from None
    return loads_targets(text, str(p))


def residual(computed: float, target: float) -> float:
    """Normalised residual of one figure (see the module docstring)."""
    if not math.isfinite(computed):
        return MISSING_RESIDUAL
    if target != 0.0 and computed != 0.0 and (computed > 0) == (target > 0):
        return math.log(computed / target)
    return (computed - target) / max(abs(target), 1e-12)


@dataclass(frozen=True)
class Measurement:
    """A model's figures against the targets.

    Attributes
    ----------
    labels
        One per fitted number (:attr:`Target.labels`).
    computed, wanted
        The model's figures and the targets [SI].
    residuals
        Unweighted residuals.
    weights
        The targets' weights, one per number.
    """

    labels: tuple[str, ...]
    computed: np.ndarray
    wanted: np.ndarray
    residuals: np.ndarray
    weights: np.ndarray

    @property
    def cost(self) -> float:
        """Weighted sum of squared residuals."""
        return float(np.sum(self.weights * self.residuals**2))

    def relative_error(self) -> np.ndarray:
        """``|c - t| / |t|`` per number (inf where the figure is missing)."""
        err = np.abs(self.computed - self.wanted) / np.maximum(np.abs(self.wanted), 1e-12)
        return np.where(np.isfinite(self.computed), err, np.inf)


def measure(evaluator: FigureEvaluator, targets: list[Target]) -> Measurement:
    """Compute every target's figure for the evaluator's model."""
    labels, computed, wanted, weights = [], [], [], []
    for t in targets:
        v = evaluator.value(t.figure, t.fields)
        vals = tuple(v) if isinstance(v, tuple) else (v,)
        for label, c, w in zip(t.labels, vals, t.value):
            labels.append(label)
            computed.append(float(c))
            wanted.append(w)
            weights.append(t.weight)
    res = np.array([residual(c, w) for c, w in zip(computed, wanted)])
    return Measurement(tuple(labels), np.array(computed), np.array(wanted), res, np.array(weights))
