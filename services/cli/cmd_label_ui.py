"""``splc label-ui DATASET --queries N --out DIR [--port 8080]``: the labelling page, and ``splc label agreement DIR``."""
from __future__ import annotations

import argparse
import socket
import sys
from pathlib import Path

from services.cli.common import add_json_flag, print_json
from services.cli.config_flags import field_choices
from services.labeller.service import LabellerConfig

DEFAULT_PORT = 8080


def add_label_ui_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("dataset", type=Path, help="dataset directory (or a collect --out directory)")
    p.add_argument("--queries", type=int, default=100, help="pairs to label (drawn as splc label draws them)")
    p.add_argument("--out", type=Path, required=True,
                   help="session directory: the event log, human_labels.jsonl and the preference dataset (a restart continues it)")
    p.add_argument("--port", type=int, default=DEFAULT_PORT, help="TCP port (0: any free one, printed at start)")
    p.add_argument("--host", default="127.0.0.1", help="address to listen on (loopback by default; name another to share the page)")
    p.add_argument("--per-pair", type=int, default=1, help="annotators wanted per pair (2 or more to measure their agreement)")
    # the pairs are splc label's: its sampler's settings, with its defaults
    p.add_argument("--sampling", choices=field_choices(LabellerConfig, "sampling"), default=LabellerConfig.sampling,
                   help="pair sampling scheme (as splc label)")
    p.add_argument("--rules", choices=field_choices(LabellerConfig, "rules"), default=LabellerConfig.rules,
                   help="SPLC rule set of the labels compared against")
    p.add_argument("--length", type=int, default=LabellerConfig.length, help="segment length L")
    p.add_argument("--seed", type=int, default=LabellerConfig.seed, help="pair sampling seed (the same as splc label's: the same pairs)")


def add_label_agreement_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("session", type=Path, help="a splc label-ui --out directory")
    add_json_flag(p)


def _fail(message: str) -> int:
    print(f"splc label-ui: {message}", file=sys.stderr)
    return 2


def _listen(host: str, port: int) -> socket.socket:
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        sock.bind((host, port))
    except OSError:
        sock.close()
        raise
    sock.listen(128)
    return sock


def run_label_ui(args: argparse.Namespace) -> int:
    if args.queries < 1 or args.per_pair < 1 or args.length < 2 or not 0 <= args.port <= 65535:
        return _fail("--queries and --per-pair must be at least 1, --length at least 2, --port in 0..65535")
    from adapters.dataset_store import dataset_root, is_dataset

    dataset = dataset_root(args.dataset)
    if not is_dataset(dataset):
        return _fail(f"{args.dataset} is not a dataset (no meta.json)")
    try:
        sock = _listen(args.host, args.port)
    except OSError as exc:
        return _fail(f"cannot listen on {args.host}:{args.port}: {exc.strerror or exc}")
    import uvicorn

    from services.label_ui.app import create_app
    from services.label_ui.session import LabelSession, SessionSettings

    settings = SessionSettings(args.queries, args.sampling, args.length, args.rules, args.seed, args.per_pair)
    try:
        session = LabelSession(dataset, args.out, settings)
    except Exception:
        sock.close()
        raise
    host, port = sock.getsockname()[:2]
    try:
        print(f"labelling page: http://{host}:{port}/ ({session.pairs} pairs, {args.per_pair} label(s) each; "
              f"session in {args.out})", flush=True)
        server = uvicorn.Server(uvicorn.Config(create_app(session), log_level="warning", access_log=False))
        server.run(sockets=[sock])
    finally:
        session.close()
        sock.close()
    return 0


def run_label_agreement(args: argparse.Namespace) -> int:
    from services.label_ui.agreement import session_agreement

    a = session_agreement(args.session)
    if args.json:
        print_json(a)
        return 0
    f = lambda x: "-" if x is None else f"{x:.3f}"  # noqa: E731
    print(f"{a['labels']} labels on {a['pairs']} pairs by {len(a['annotators'])} annotators")
    for b in a["between_annotators"]["pairs_of_annotators"]:
        print(f"  {' & '.join(b['annotators']):<30} n {b['n']:<5} agreement {f(b['agreement'])}  kappa {f(b['kappa'])}")
    print(f"  mean kappa between annotators (Light's): {f(a['between_annotators']['mean_kappa'])}")
    s = a["people_vs_splc"]
    print(f"people vs SPLC: n {s['all']['n']}, agreement {f(s['all']['agreement'])}, kappa {f(s['all']['kappa'])}")
    for k, v in s["by_criterion"].items():
        print(f"  criterion {k:<16} n {v['n']:<5} agreement {f(v['agreement'])}  kappa {f(v['kappa'])}")
    return 0
