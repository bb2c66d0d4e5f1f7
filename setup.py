"""Build hook: the wheel carries the repository's ``models/`` and ``problems/`` as package data.

Everything else about the package is in ``pyproject.toml``. The two folders stay at the top of
the repository (the single source); ``build_py`` copies every file in them, whatever its name,
into ``planner/_data/`` of the build, where :func:`planner._data.data_dir` finds them. An
editable install copies nothing: there the folders are found in the checkout itself.
"""

from __future__ import annotations

import os
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

ROOT = Path(__file__).resolve().parent
DATA_FOLDERS = ("models", "problems")  # (the same list as planner._data.DATA_FOLDERS)


def data_files() -> list[tuple[Path, Path]]:
    """(source file, path inside the package ``planner``) of every shipped data file."""
    out = []
    for kind in DATA_FOLDERS:
        source = ROOT / kind
        if not source.is_dir():
            raise FileNotFoundError(f"{source}: the wheel must carry this folder")
        for path in sorted(source.rglob("*")):
            if path.is_file() and "__pycache__" not in path.parts:
                out.append((path, Path("_data") / kind / path.relative_to(source)))
    return out


class BuildPyWithData(build_py):
    """``build_py`` that also copies ``models/`` and ``problems/`` into ``planner/_data``."""

    def _copies_data(self) -> bool:
        return not getattr(self, "editable_mode", False)  # editable: the checkout's folders in place

    def run(self) -> None:
        super().run()
        if self._copies_data():
            for source, inside in data_files():
                target = Path(self.build_lib) / "planner" / inside
                self.mkpath(os.fspath(target.parent))
                self.copy_file(os.fspath(source), os.fspath(target))

    def get_outputs(self, include_bytecode: bool = True) -> list[str]:
        outputs = list(super().get_outputs(include_bytecode))
        if self._copies_data():
            outputs += [os.fspath(Path(self.build_lib) / "planner" / inside) for _, inside in data_files()]
        return outputs


setup(cmdclass={"build_py": BuildPyWithData})
