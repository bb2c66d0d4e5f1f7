"""The planner's compiled functions, built in the background while the service already serves.

On a machine whose disk cache lacks them, the workers start on CasADi's virtual machine (the
same plans, some 3-5x slower). Once they are ready, the service runs ``centaurob compile
--background`` in a child process at low priority (minutes, once per machine and code
version; not at all when every worker found the compiled functions). When it has finished,
each worker switches to the compiled functions the next time it is idle
(:meth:`planner.api.Planner.refresh_compiled`). Stopping the service stops the child (and
the compiler it runs); should the service die, the child notices and exits. Whatever it had
compiled by then stays in the cache.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from typing import Any

from service.logs import JsonLog

__all__ = ["BackgroundCompile"]


class BackgroundCompile:
    """One ``centaurob compile`` child process and the thread that logs its end.

    Parameters
    ----------
    model
        Model file (the shipped one when None).
    log
        The service's log: events ``compile`` with ``state`` started, finished (``seconds``),
        stopped (``signal``) or failed (``returncode``, the last lines of its output).
    command
        The command to run instead of ``python -m planner.cli compile --background [--model F]``
        (tests).
    """

    def __init__(self, model: str | None, log: JsonLog, command: list[str] | None = None) -> None:
        self.model = model
        self.log = log
        self.command = command
        self.proc: subprocess.Popen | None = None
        self.finished = threading.Event()
        self.returncode: int | None = None

    def start(self) -> None:
        cmd = self.command or ([sys.executable, "-m", "planner.cli", "compile", "--background"]
                               + (["--model", self.model] if self.model else []))
        env = dict(os.environ, CENTAUROB_COMPILED="1")
        # its own process group (stopped with the compiler it runs); it lowers its own
        # priority and exits should this process die (``--background``)
        self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, env=env,
                                     stdin=subprocess.DEVNULL, start_new_session=True)
        self.log.event("compile", state="started", pid=self.proc.pid)
        threading.Thread(target=self._watch, name="background-compile", daemon=True).start()

    def _watch(self) -> None:
        assert self.proc is not None
        t0 = time.monotonic()
        out, _ = self.proc.communicate()
        self.returncode = self.proc.returncode
        if self.returncode == 0:
            self.log.event("compile", state="finished", seconds=round(time.monotonic() - t0, 1))
        elif self.returncode < 0 or self.returncode == 128 + signal.SIGTERM:  # killed, or unwound on SIGTERM
            self.log.event("compile", state="stopped",
                           signal=-self.returncode if self.returncode < 0 else int(signal.SIGTERM))
        else:
            tail = out.decode(errors="replace").strip().splitlines()[-5:]
            self.log.event("compile", state="failed", returncode=self.returncode, output=tail)
        self.finished.set()

    def stop(self) -> None:
        """Stop the child (its whole process group: the compiler too) if it still runs."""
        proc: Any = self.proc
        if proc is None or proc.poll() is not None:
            return
        try:
            os.killpg(proc.pid, signal.SIGTERM)
            proc.wait(5.0)
        except (ProcessLookupError, subprocess.TimeoutExpired):
            try:
                os.killpg(proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        self.finished.wait(5.0)
