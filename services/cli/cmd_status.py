"""``splc status``: running services (liveliness tokens) and their counters."""
from __future__ import annotations

import argparse

from adapters.bus.config import add_bus_arguments
from services.cli.common import add_json_flag, print_json


def add_status_arguments(p: argparse.ArgumentParser) -> None:
    add_json_flag(p)
    p.add_argument("--timeout", type=float, default=1.5, help="seconds to wait for answers")
    add_bus_arguments(p)


def collect_status(bus: object, timeout_s: float) -> list[dict[str, object]]:
    from adapters.bus import Bus
    from contracts import ContractError, ServiceStatus, keys

    assert isinstance(bus, Bus)
    rows: list[dict[str, object]] = []
    for token in bus.tokens(keys.HEALTH_ALL, timeout_s):
        name = keys.service_of_health_key(token)
        replies = bus.query(keys.service_query(name, "status"), timeout_s=timeout_s, max_bytes=ServiceStatus.MAX_BYTES)
        row: dict[str, object] = {"service": name, "alive": True, "state": "unresponsive"}
        for _key, payload in replies[:1]:
            try:
                st = ServiceStatus.decode(payload)
            except ContractError as exc:
                row["state"] = f"bad status reply: {exc}"
                continue
            row.update(kind=st.kind, state=st.state, pid=st.pid, uptime_s=round(st.uptime_s, 1), received=st.received,
                       published=st.published, dropped=st.dropped, lost=st.lost, detail=st.detail, message=st.message)
        rows.append(row)
    return rows


def run_status(args: argparse.Namespace) -> int:
    import time

    from adapters.bus import Bus, bus_config_from_args

    with Bus.open(bus_config_from_args(args, args.bus_config)) as bus:
        time.sleep(0.3)  # let the mesh form before asking
        rows = collect_status(bus, args.timeout)
    if args.json:
        print_json({"services": rows})
        return 0
    if not rows:
        print("no services running")
        return 0
    print_table(rows)
    return 0


_COLUMNS = (("service", "service"), ("kind", "kind"), ("state", "state"), ("pid", "pid"), ("uptime_s", "uptime_s"),
            ("recv", "received"), ("pub", "published"), ("drop", "dropped"), ("lost", "lost"), ("message", "message"))
_LEFT = {"service", "kind", "state", "message"}


def print_table(rows: list[dict[str, object]]) -> None:
    """One row per service; columns as wide as their widest cell, so long kinds never run into the state,
    and the message (a long job's progress, e.g. ``step 300/1000: loss 0.58``) last."""
    cells = [[str(r.get(key, "")) for _, key in _COLUMNS] for r in rows]
    widths = [max(len(title), *(len(c[i]) for c in cells)) for i, (title, _) in enumerate(_COLUMNS)]

    def line(values: list[str]) -> str:
        parts = [v.ljust(w) if title in _LEFT else v.rjust(w) for v, w, (title, _) in zip(values, widths, _COLUMNS)]
        return "  ".join(parts).rstrip()

    print(line([title for title, _ in _COLUMNS]))
    for c in cells:
        print(line(c))
