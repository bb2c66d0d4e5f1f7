"""A dictionary that keeps its most recently used entries only.

The planner keeps, per grid size it meets, an NLP structure with its solver instances and,
per step kind and size, the last solution, its problem and its dense check (warm starts for
the next step of that size). Each costs 40-140 MB (docs/service.md, *Memory*); a
:class:`BoundedDict` caps how many are kept, so that a process's memory stays bounded over
any number of distinct requests: the least recently used entry goes first, and a step of its
size is planned again from its guess, on a structure built again.

>>> d = BoundedDict(2)
>>> d["a"], d["b"] = 1, 2
>>> d["a"]  # read: "a" is now the most recent
1
>>> d["c"] = 3  # "b" goes
>>> list(d), d.dropped
(['a', 'c'], 1)
"""

from __future__ import annotations

from collections import OrderedDict
from typing import Any

__all__ = ["BoundedDict", "keep_recent"]


class BoundedDict(OrderedDict):
    """An :class:`~collections.OrderedDict` of at most ``maxsize`` entries: reading (``d[k]``,
    ``get``) or writing an entry makes it the most recent; writing past ``maxsize`` drops the
    least recent one."""

    def __init__(self, maxsize: int) -> None:
        if maxsize < 1:
            raise ValueError(f"maxsize must be at least 1, got {maxsize}")
        super().__init__()
        self.maxsize = maxsize
        self.dropped = 0  #: how many entries were dropped so far

    def __getitem__(self, key: Any) -> Any:
        value = super().__getitem__(key)
        self.move_to_end(key)
        return value

    def get(self, key: Any, default: Any = None) -> Any:
        if key in self:
            return self[key]
        return default

    def __setitem__(self, key: Any, value: Any) -> None:
        super().__setitem__(key, value)
        self.move_to_end(key)
        while len(self) > self.maxsize:
            self.popitem(last=False)
            self.dropped += 1


def keep_recent(d: OrderedDict, keep: int) -> int:
    """Drop the least recently used entries of ``d`` until at most ``keep`` are left (a
    process under memory pressure: :meth:`planner.api.Planner.shrink`); how many went."""
    dropped = 0
    while len(d) > max(0, keep):
        d.popitem(last=False)
        dropped += 1
    return dropped
