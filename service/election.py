"""Which instance serves the shared keys ``<prefix>/step`` and ``<prefix>/gait``.

zenoh delivers a query to every queryable that matches it unless one of them is declared
complete, and even then a query from a client-mode session reached every complete one in our
tests (zenoh 1.10), so two instances both declaring the shared keys would both plan every
request. Exactly one instance declares them: the *leader*, the live instance with the smallest
id (ids from the liveliness tokens, :class:`service.routing.InstanceDirectory`). Each
instance decides for itself from the same tokens, so they agree once the tokens have
propagated (milliseconds on a LAN):

- the leader's token vanishes (it stopped, or its link closed): the next smallest id declares
  the shared keys at once;
- an instance with a smaller id joins: the old leader withdraws at once when it sees the new
  token, and the newcomer declares only ``handover_s`` later, so that the two never serve the
  shared keys at the same moment (a query in that gap finds no queryable and gets no reply at
  once; :class:`service.client.PlannerClient` asks again). Default ids start with the start
  time, so a newcomer normally has the larger id and no hand-over happens at all.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

from service.logs import JsonLog
from service.routing import InstanceDirectory

__all__ = ["Election"]


class Election:
    """Declares and withdraws the shared keys as this instance gains and loses leadership.

    Parameters
    ----------
    directory
        The live instances.
    instance_id
        This instance's id (its token must be declared before :meth:`start`).
    on_elected, on_deposed
        Declare / withdraw the shared queryables (called from the election's own thread).
    log
        Where ``leader`` events go.
    handover_s
        How long a newcomer with the smallest id waits before it takes over [s].
    """

    def __init__(self, directory: InstanceDirectory, instance_id: str, on_elected: Callable[[], None],
                 on_deposed: Callable[[], None], log: JsonLog, handover_s: float = 0.5) -> None:
        self.directory = directory
        self.id = instance_id
        self.on_elected = on_elected
        self.on_deposed = on_deposed
        self.log = log
        self.handover_s = handover_s
        self.leader = False
        self._wake = threading.Event()
        #: set once the first decision is made (the shared keys declared here, or not)
        self.settled = threading.Event()
        self._stopped = False
        self._lock = threading.Lock()
        self._thread = threading.Thread(target=self._run, name="election", daemon=True)

    def start(self) -> None:
        # zenoh's callback thread only wakes the election: declaring a queryable from
        # inside a zenoh callback is not something to rely on
        self.directory.add_listener(lambda _instance, _present: self._wake.set())
        self._thread.start()

    def _should_lead(self) -> bool:
        others = [i for i in self.directory.alive() if i != self.id]
        return all(self.id < i for i in others)

    def _run(self) -> None:
        first = True
        while True:
            self._wake.clear()  # (before looking: a change from now on wakes the next round)
            with self._lock:
                if self._stopped:
                    self.settled.set()
                    return
                should = self._should_lead()
                if should and not self.leader:
                    takeover = first and bool([i for i in self.directory.alive() if i != self.id])
                else:
                    takeover = False
            if should and not self.leader and takeover:
                # the old leader withdraws when it sees our token; give it the time to
                time.sleep(self.handover_s)
                first = False
                continue
            with self._lock:
                if self._stopped:
                    self.settled.set()
                    return
                if should and not self.leader and self._should_lead():
                    self.on_elected()
                    self.leader = True
                    self.log.event("leader", instance=self.id, state="elected", alive=self.directory.alive())
                elif not should and self.leader:
                    self.on_deposed()
                    self.leader = False
                    self.log.event("leader", instance=self.id, state="withdrawn", alive=self.directory.alive())
            self.settled.set()
            first = False
            self._wake.wait(1.0)

    def stop(self) -> None:
        """Withdraw the shared keys (if held) and end the election."""
        with self._lock:
            self._stopped = True
            if self.leader:
                self.on_deposed()
                self.leader = False
                self.log.event("leader", instance=self.id, state="withdrawn", reason="stop")
        self._wake.set()
        self._thread.join(2.0)
