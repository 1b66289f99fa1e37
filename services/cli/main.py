"""``splc``: launch services and pipelines, inspect the bus, manage recordings.

Subcommands import their modules lazily so ``splc --help`` stays fast and never
imports torch.
"""
from __future__ import annotations

import argparse
import importlib
import os
import signal
import sys
from typing import Sequence

from contracts.errors import SplcError

EXIT_ERROR = 2

# subcommand -> (module with add_arguments(parser) and run(args) -> int, one-line help)
COMMANDS: dict[str, tuple[str, str]] = {
    "pipeline": ("services.cli.cmd_pipeline", "the main job: collect, label, reward, relabel, train, evaluate, each as service processes"),
    "compare": ("services.cli.cmd_compare", "Table III: {HR, HPR, RPR, SPLC} x {IQL, CQL, TD3+BC} x seeds, shared data, mean and 95-percent interval over seeds"),
    "progress": ("services.cli.cmd_progress", "what a run directory has finished and how far its trainings under way are (steps, rate, hours to go)"),
    "up": ("services.cli.cmd_up", "start a deploy profile's services and supervise them"),
    "status": ("services.cli.cmd_status", "list running services and their health"),
    "recover": ("services.cli.cmd_recordings", "salvage an MCAP file left by a killed recorder"),
    "replay": ("services.cli.cmd_replay", "republish a recording onto the bus"),
    "collect": ("services.cli.cmd_collect", "collect an offline dataset: simulator, behaviour policy and recorder over the bus"),
    "label": ("services.cli.cmd_label", "label segment pairs of a dataset (splc, hpr or human) into a preference dataset"),
    "label-ui": ("services.cli.cmd_label_ui", "a labelling page in the browser: people label the pairs splc label would draw"),
    "label-agreement": ("services.cli.cmd_label_ui", "agreement of a label-ui session, between annotators and with SPLC (also: splc label agreement DIR)"),
    "reward": ("services.cli.cmd_reward", "train a reward model from preferences, or relabel a dataset with it"),
    "perceive": ("services.cli.cmd_perceive", "give a dataset the leg tracker's view of its transitions, replaying its episodes with LiDAR scans"),
    "train": ("services.cli.cmd_train", "offline RL (IQL, CQL, TD3+BC) on a reward column of a dataset"),
    "evaluate": ("services.cli.cmd_evaluate", "run a policy on the fixed test cases through the simulator and report Table III metrics"),
    "trial": ("services.cli.cmd_trial", "closed-loop episodes of a policy on the emulated robot (turtlebot-emulated), judged by its ground truth"),
    "dataset": ("services.cli.cmd_dataset", "build an offline dataset from recordings, or print its statistics"),
    "bench": ("services.cli.cmd_bench", "benchmarks that print figures (bus, sim, ...)"),
    "view": ("services.cli.cmd_view", "a live Foxglove view of one robot's streams (Foxglove WebSocket on 127.0.0.1:8765)"),
    "export": ("services.cli.cmd_export", "a recording as Foxglove MCAP (foxglove) or a ROS 2 bag (rosbag2)"),
    "import": ("services.cli.cmd_import", "a ROS 2 bag's /scan and /odom (a TurtleBot 4 run) as a recording"),
    "render": ("services.cli.cmd_render", "draw an episode of a dataset (PNG) or animate it (GIF)"),
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="splc", description="SPLC: social preference learning for crowd robot navigation")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name, (module, help_text) in COMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        p.set_defaults(_module=module, _name=name)
        mod = importlib.import_module(module)
        getattr(mod, f"add_{name.replace('-', '_')}_arguments", getattr(mod, "add_arguments", lambda _p: None))(p)
    return parser


SPELLINGS = {("label", "agreement"): "label-agreement"}
"""Two-word commands that argparse would read as a command and a positional argument."""


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if tuple(argv[:2]) in SPELLINGS:
        argv = [SPELLINGS[tuple(argv[:2])], *argv[2:]]  # type: ignore[index]
    args = build_parser().parse_args(argv)
    mod = importlib.import_module(args._module)
    runner = getattr(mod, f"run_{args._name.replace('-', '_')}", None) or getattr(mod, "run")
    # SIGTERM (kill, systemd, a job runner) takes Ctrl-C's way out, so that the launchers' finally blocks stop
    # the services they started: those run in their own sessions and would otherwise outlive us.
    signal.signal(signal.SIGTERM, _interrupt)
    try:
        from adapters.bus.config import bus_config_from_environ  # not at the top: zenoh only for a command that runs

        # The process's one look at its environment: commands get the bus as a value, nothing below reads SPLC_HUB.
        args.bus_config = bus_config_from_environ(os.environ)
        return int(runner(args) or 0)
    except SplcError as exc:  # a bad setting, file or field: one line that names it, not a traceback
        spoken = {name: " ".join(words) for words, name in SPELLINGS.items()}.get(args._name, args._name)
        print(f"splc {spoken}: {exc}", file=sys.stderr)
        return EXIT_ERROR
    except KeyboardInterrupt:  # Ctrl-C: the services were stopped on the way out (launcher/job finally blocks)
        print(f"splc {args._name}: interrupted", file=sys.stderr)
        return 130


def _interrupt(signum: int, _frame: object) -> None:
    raise KeyboardInterrupt(signal.Signals(signum).name)


if __name__ == "__main__":
    sys.exit(main())
