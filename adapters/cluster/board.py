"""The cells under way on a cluster, shown to ``splc status`` as services of kind ``cell``.

The driver declares a health token and answers status queries for each running cell on its own bus
(the bus ``splc status`` asks), so one command lists a machine's services and a cluster's cells alike:
the node a cell runs on, its step, rate and ETA.
"""
from __future__ import annotations

import os
import threading
import time
from typing import Any

from adapters.bus import Bus
from contracts import ServiceStatus, keys


class CellBoard:
    def __init__(self, bus: Bus) -> None:
        self.bus = bus
        self._cells: dict[str, dict[str, Any]] = {}
        self._handles: dict[str, tuple[Any, Any]] = {}
        self._lock = threading.Lock()

    @staticmethod
    def service_name(cell: str) -> str:
        return f"cell-{cell}"

    def update(self, cell: str, **fields: Any) -> None:
        with self._lock:
            fresh = cell not in self._cells
            entry = self._cells.setdefault(cell, {"since": time.monotonic()})
            entry.update(fields)
        if fresh:
            name = self.service_name(cell)
            queryable = self.bus.session.declare_queryable(keys.service_query(name, "status"),
                                                           lambda q, c=cell: self._reply(q, c))
            token = self.bus.session.liveliness().declare_token(keys.health(name))
            with self._lock:
                self._handles[cell] = (queryable, token)

    def status(self, cell: str) -> ServiceStatus:
        with self._lock:
            e = dict(self._cells.get(cell, {}))
        step, steps, rate = e.get("step"), e.get("steps"), e.get("steps_per_s")
        detail = {"attempt": float(e.get("attempt", 1))}
        message = f"node {e.get('node', '?')}"
        if step is not None and steps:
            detail.update(step=float(step), steps=float(steps))
            message += f": step {step:.0f}/{steps:.0f}"
            if rate:
                eta = (steps - step) / rate
                detail.update(steps_per_s=float(rate), eta_s=float(eta))
                message += f", {rate:.0f} steps/s, ETA {eta:.0f} s"
        return ServiceStatus(service=self.service_name(cell), kind="cell", state="ready", pid=os.getpid(),
                             uptime_s=time.monotonic() - e.get("since", time.monotonic()), received=0, published=0,
                             dropped=0, lost=0, detail=detail, message=message)

    def _reply(self, query: Any, cell: str) -> None:
        query.reply(query.key_expr, self.status(cell).encode())

    def remove(self, cell: str) -> None:
        with self._lock:
            self._cells.pop(cell, None)
            handles = self._handles.pop(cell, None)
        if handles is not None:
            for h in handles:
                try:
                    h.undeclare()
                except Exception:  # the session is closing
                    pass

    def close(self) -> None:
        """Takes the cells off the bus and closes it (the board's own session)."""
        for cell in list(self._cells):
            self.remove(cell)
        self.bus.close()
