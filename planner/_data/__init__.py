"""Where the shipped data lives: the robot models and the problem files.

The repository keeps them in its top-level ``models/`` and ``problems/`` folders, the single
source. A wheel carries them as package data: the build (``setup.py``, ``build_py``) copies
every file of both folders into ``planner/_data/models`` and ``planner/_data/problems`` of the
wheel, so no second copy is committed. :func:`data_dir` finds them either way: beside this
file in an installed wheel, else in the checkout that holds this package (a source tree or an
editable install).

Problem files name their model relative to themselves (``../models/centaurob.toml``); the two
folders keep that relation in the wheel too.
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

__all__ = ["data_dir", "DATA_FOLDERS"]

#: the top-level folders of the repository that the wheel carries
DATA_FOLDERS: tuple[str, ...] = ("models", "problems")


def data_dir(kind: Literal["models", "problems"]) -> Path:
    """The folder of the shipped ``models`` or ``problems``.

    Returns
    -------
    Path
        ``planner/_data/<kind>`` of an installed wheel, else ``<checkout>/<kind>``. The folder
        may not exist (a checkout without it); callers report the missing file by name.
    """
    if kind not in DATA_FOLDERS:
        raise ValueError(f"kind must be one of {DATA_FOLDERS}, got {kind!r}")
    here = Path(__file__).resolve().parent
    installed = here / kind
    if installed.is_dir():
        return installed
    return here.parent.parent / kind
