"""Whether the planner runs on C-compiled functions: the C compiler and ``$CENTAUROB_COMPILED``.

Kept free of CasADi so that the service process can decide without importing the planner.
"""

from __future__ import annotations

import os
import shutil

__all__ = ["compile_mode", "compiler_path"]

_MODES = {"1": "build", "build": "build", "0": "off", "off": "off", "cached": "cached", "": "cached"}


def compiler_path() -> str | None:
    """The C compiler (``$CC``, else ``gcc``, else ``cc``), or None."""
    return shutil.which(os.environ.get("CC", "gcc")) or shutil.which("cc")


def compile_mode(compiled: bool | None = None) -> str:
    """``"build"`` (compile what is missing), ``"cached"`` (use the compiled functions when all
    are in the disk cache) or ``"off"`` (CasADi's virtual machine).

    Parameters
    ----------
    compiled
        True (build) or False (off); None: ``$CENTAUROB_COMPILED`` (``1`` build, ``0`` off,
        ``cached``), cached when unset.

    Raises
    ------
    ValueError
        ``$CENTAUROB_COMPILED`` has another value (the message names the variable).
    """
    if compiled is not None:
        return "build" if compiled else "off"
    env = os.environ.get("CENTAUROB_COMPILED", "cached").strip().lower()
    if env not in _MODES:
        raise ValueError(f"CENTAUROB_COMPILED={env!r}: expected 1 (build), 0 (off) or cached")
    return _MODES[env]
