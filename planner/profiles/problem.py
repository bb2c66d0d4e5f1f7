"""Problem files (``problems/*.toml``): a model, a start, a list of steps and options.

::

    model = "models/centaurob.toml"   # optional; relative to the problem file, else the cwd
    rate_hz = 200                     # optional
    id = "straight-walk"              # optional
    [start]                           # optional: hip, foot1, foot2 poses {p, q} (+ twists)
    [options]                         # optional: the step request's options, for every step
    [[steps]]                         # one table per step: step-request fields without id
    kind = "straight"
    length = 0.5

A problem is named by its path or, for the shipped ones, by its name alone
(``straight_walk``, :func:`resolve_problem`): those are found in the checkout's ``problems/``
or in the copy an installed wheel carries (:func:`planner._data.data_dir`).

:func:`load_problem` checks the file's own structure (TOML syntax, known top-level keys,
``steps`` a non-empty array of tables, ``model`` an existing file) and returns the model
path and the gait payload; the steps themselves are validated by
:func:`planner.requests.normalize_gait` when planned. Every error is a
:class:`ProblemError` naming the offending key (``model``, ``steps[2]``, ...). The planner's
own validation errors (:class:`planner.requests.InvalidRequest`) name gait fields, which are
the problem file's keys too (``steps[2].length``, ``start.hip.q``, ``options.solver``).
"""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

from planner.errors import ErrorCode, PlannerError

__all__ = ["ProblemError", "load_problem", "resolve_problem", "shipped_problems", "TOP_LEVEL_KEYS"]

#: keys a problem file may have at its top level
TOP_LEVEL_KEYS = ("model", "rate_hz", "id", "start", "options", "steps", "terrain")


class ProblemError(PlannerError, ValueError):
    """A bad problem file; ``details['key']`` (and :attr:`key`) name the offending key."""

    code = ErrorCode.INVALID_REQUEST

    def __init__(self, path: str | Path, key: str, problem: str) -> None:
        super().__init__(f"{path}: key '{key}': {problem}", key=key, file=str(path))
        self.key = key


def shipped_problems() -> list[str]:
    """Names of the shipped problem files (``problems/*.toml`` without the suffix), sorted."""
    from planner._data import data_dir

    folder = data_dir("problems")
    return sorted(p.stem for p in folder.glob("*.toml")) if folder.is_dir() else []


def resolve_problem(problem: str | Path) -> Path:
    """The file of a problem given by path or by the name of a shipped one.

    Parameters
    ----------
    problem
        A path to a ``.toml`` file, or a bare name such as ``straight_walk`` (or
        ``straight_walk.toml``) of a shipped problem. An existing file wins over a shipped name.

    Raises
    ------
    ProblemError
        Key ``file``: no such file, and no shipped problem of that name (the shipped ones are
        listed).
    """
    from planner._data import data_dir

    path = Path(problem)
    if path.is_file():
        return path
    if path.parent == Path(".") and path.name:  # a bare name: a shipped problem?
        name = path.name[:-5] if path.name.endswith(".toml") else path.name
        candidate = data_dir("problems") / f"{name}.toml"
        if candidate.is_file():
            return candidate
    shipped = ", ".join(shipped_problems()) or "none found"
    raise ProblemError(path, "file", f"no such file, nor a shipped problem of that name (shipped: {shipped})")


def _resolve_model(path: Path, value: Any) -> Path | None:
    if value is None:
        return None
    if not isinstance(value, str) or not value:
        raise ProblemError(path, "model", "expected the path of a model file (a string)")
    for base in (path.parent, Path.cwd()):
        candidate = (base / value).resolve()
        if candidate.is_file():
            return candidate
    raise ProblemError(path, "model", f"model file '{value}' not found next to the problem file or in the "
                                      "working directory")


def load_problem(path: str | Path) -> tuple[Path | None, dict[str, Any]]:
    """Read a problem file.

    Parameters
    ----------
    path
        The ``.toml`` file, or the name of a shipped problem (:func:`resolve_problem`).

    Returns
    -------
    (model_path, gait)
        ``model_path`` (None: the default model) and the gait payload ``{"steps": [...],
        "rate_hz"?, "options"?, "start"?, "id"?}`` for :meth:`planner.api.Planner.plan_gait`.

    Raises
    ------
    ProblemError
        Naming the key (``file`` when the file cannot be read or parsed).
    """
    path = Path(path)
    if not path.exists():
        path = resolve_problem(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ProblemError(path, "file", f"cannot be read ({exc.strerror})") from None
    except UnicodeDecodeError as exc:
        raise ProblemError(path, "file", f"not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ProblemError(path, "file", f"not valid TOML: {exc}") from None
    except ValueError as exc:  # e.g. an integer of more than 4300 digits
        raise ProblemError(path, "file", f"not accepted as TOML: {str(exc).split(':')[0]}") from None
    for key in data:
        if key not in TOP_LEVEL_KEYS:
            raise ProblemError(path, key, f"unknown key (expected one of {list(TOP_LEVEL_KEYS)})")
    steps = data.get("steps")
    if steps is None:
        raise ProblemError(path, "steps", "missing: a problem lists its steps as [[steps]] tables")
    if not isinstance(steps, list) or not steps or not all(isinstance(s, dict) for s in steps):
        raise ProblemError(path, "steps", "expected one or more [[steps]] tables")
    for i, step in enumerate(steps):
        if "id" in step:
            raise ProblemError(path, f"steps[{i}].id", "steps of a problem carry no id (the problem's 'id' names it)")
    for key in ("start", "options", "terrain"):
        if key in data and not isinstance(data[key], dict):
            raise ProblemError(path, key, "expected a table")
    model = _resolve_model(path, data.get("model"))
    gait: dict[str, Any] = {"steps": [dict(s) for s in steps]}
    for key in ("rate_hz", "options", "start", "id", "terrain"):
        if key in data:
            gait[key] = data[key]
    if "terrain" in gait and gait["terrain"].get("default") == "none":
        # (TOML has no null: 'default = "none"' says there is no ground off the patches)
        gait["terrain"] = {**gait["terrain"], "default": None}
    return model, gait
