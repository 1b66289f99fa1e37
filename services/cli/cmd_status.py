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
        replies = bus.query(keys.service_query(name, "status"), timeout_s=timeout_s)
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

    with Bus.open(bus_config_from_args(args)) as bus:
        time.sleep(0.3)  # let the mesh form before asking
        rows = collect_status(bus, args.timeout)
    if args.json:
        print_json({"services": rows})
        return 0
    if not rows:
        print("no services running")
        return 0
    print(f"{'service':<16}{'kind':<12}{'state':<12}{'pid':>8}{'uptime_s':>10}{'recv':>10}{'pub':>10}{'drop':>7}{'lost':>7}")
    for r in rows:
        print(f"{r['service']:<16}{r.get('kind', '?'):<12}{r['state']:<12}{r.get('pid', ''):>8}{r.get('uptime_s', ''):>10}"
              f"{r.get('received', ''):>10}{r.get('published', ''):>10}{r.get('dropped', ''):>7}{r.get('lost', ''):>7}")
    return 0
