"""Each job setting has one default, its service config's: a command generated from a config (``splc train``,
``splc reward train``, ``splc reward relabel``) sends the service exactly that config's defaults when given
only its required flags, and its --help documents every setting once, with the field's docstring."""
from __future__ import annotations

import argparse
import dataclasses
import importlib
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import pytest

from adapters.bus import BusConfig

from services.cli.cmd_perceive import PERCEIVE_FLAGS
from services.cli.cmd_reward import RELABEL_FLAGS, REWARD_FLAGS
from services.cli.cmd_train import TRAIN_FLAGS
from services.cli.config_flags import ConfigFlags
from services.cli.main import build_parser
from services.runtime.config import config_to_dict, field_docs

pytestmark = pytest.mark.unit
REPO = Path(__file__).resolve().parents[2]


def _dataset(root: Path) -> Path:
    (root / "d").mkdir()
    (root / "d" / "meta.json").write_text("{}")
    (root / "d" / "reward_splc.npy").write_bytes(b"")  # relabelled: the trainer's default column is there
    return root / "d"


def _labels(root: Path) -> Path:
    (root / "l").mkdir()
    (root / "l" / "preferences.npz").write_bytes(b"")
    return root / "l"


def _model(root: Path) -> Path:
    (root / "reward_model.pt").write_bytes(b"")
    return root / "reward_model.pt"


@dataclasses.dataclass(frozen=True)
class Command:
    words: tuple[str, ...]
    flags: ConfigFlags[Any]
    service: str
    """The service's entry in the job's overrides (its name in the deploy profile)."""
    own: frozenset[str]
    """The command's flags that are no config field's."""
    required: Callable[[Path], dict[str, Path]]
    """The required settings (field -> a path made under the test's directory); --model is required with the default column."""


COMMANDS = [
    Command(("train",), TRAIN_FLAGS, "trainer", frozenset({"--world", "--out", "--json"}),
            lambda root: {"dataset": _dataset(root)}),
    Command(("reward", "train"), REWARD_FLAGS, "reward", frozenset({"--out", "--json"}),
            lambda root: {"labels": _labels(root)}),
    Command(("reward", "relabel"), RELABEL_FLAGS, "relabel", frozenset({"--out", "--json"}),
            lambda root: {"dataset": _dataset(root), "reward_model": _model(root)}),
    Command(("perceive",), PERCEIVE_FLAGS, "perceive", frozenset({"--out", "--json"}),
            lambda root: {"dataset": _dataset(root)}),
]
IDS = [" ".join(c.words) for c in COMMANDS]


def _parser(words: tuple[str, ...]) -> argparse.ArgumentParser:
    parser = build_parser()
    for word in words:
        sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
        parser = sub.choices[word]
    return parser


@pytest.mark.parametrize("command", COMMANDS, ids=IDS)
def test_required_flags_alone_give_the_service_its_config_defaults(command: Command, tmp_path: Path,
                                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    import services.jobs.learning

    sent: list[dict[str, dict[str, Any]]] = []

    def run_job(profile: str, overrides: dict[str, dict[str, Any]], out: Path, *_a: Any, **_kw: Any) -> SimpleNamespace:
        sent.append(overrides)
        return SimpleNamespace(ok=True, outputs={}, metrics={}, message="")

    monkeypatch.setattr(services.jobs.learning, "run_job", run_job)
    required = command.required(tmp_path)
    out = tmp_path / "out"
    argv = [*command.words, *(a for k, p in required.items() for a in (command.flags.flag(k), str(p))), "--out", str(out)]
    args = build_parser().parse_args(argv)
    args.bus_config = BusConfig()  # what splc's main adds from the environment
    assert getattr(importlib.import_module(args._module), f"run_{args._name}")(args) == 0
    expected = config_to_dict(command.flags.config(**{k: str(p.resolve()) for k, p in required.items()}, out_dir=str(out)))
    given = sent[0][command.service]
    differ = {k: (given.get(k), v) for k, v in expected.items() if k not in ("name", "log_level") and given.get(k) != v}
    assert not differ, f"sent (value, the config's default): {differ}"
    assert set(given) == set(expected) - {"name", "log_level"}  # the launcher names the process; the profile keeps its log level


@pytest.mark.parametrize("command", COMMANDS, ids=IDS)
def test_help_has_one_text_per_setting_its_docstring(command: Command, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("COLUMNS", "10000")  # one line per flag: the texts are found whole
    parser = _parser(command.words)
    text = " ".join(parser.format_help().split())
    cls = command.flags.config
    fields = {f.name for f in dataclasses.fields(cls)}
    skipped = command.flags.skipped
    assert set(skipped) <= fields and all(skipped.values())  # each field the command sets itself says why
    generated = fields - set(skipped)
    docs = field_docs(cls)
    for name in generated:
        doc = " ".join(docs[name].split())
        assert doc and text.count(doc) == 1, f"{name}: its docstring is in --help {text.count(doc)} times"
    options = {s for a in parser._actions for s in a.option_strings if s.startswith("--")}
    # A hand-written flag for a setting (its field excluded) would show here, with its own default and text.
    assert options - {"--help"} == {command.flags.flag(n) for n in generated} | command.own


def test_tracker_replay_needs_the_datasets_tracker_view(tmp_path: Path) -> None:
    import json

    from services.runtime import ConfigError, build_config
    from services.trainer.service import TrainerConfig

    d = _dataset(tmp_path)
    with pytest.raises(ConfigError, match=r"^perception: .*splc perceive"):
        build_config(TrainerConfig, {"dataset": str(d), "perception": "tracker-replay"})
    (d / "meta.json").write_text(json.dumps({"observation_views": {"tracker": {}}}))
    cfg = build_config(TrainerConfig, {"dataset": str(d), "perception": "tracker-replay"})
    assert cfg.rl_config().perception == "truth"  # its observations are the tracker's already: no augmentation on top


def test_the_trainer_learns_from_any_column_the_dataset_has_and_refuses_one_it_lacks(tmp_path: Path) -> None:
    from services.runtime import ConfigError, build_config
    from services.trainer.service import TrainerConfig

    d = _dataset(tmp_path)
    (d / "reward_splc.npy").unlink()
    for column in ("hr", "w-auc"):  # the column files, as several relabellings into one directory leave them
        (d / f"reward_{column}.npy").write_bytes(b"")
    assert build_config(TrainerConfig, {"dataset": str(d), "reward": "w-auc"}).reward == "w-auc"  # a name relabel gave
    assert build_config(TrainerConfig, {"dataset": str(d), "reward": "env"}).reward == "env"  # the simulator's, always there
    with pytest.raises(ConfigError, match=r"^reward: .* has no reward column 'splc' \(has: env, hr, w-auc; `splc reward relabel"):
        build_config(TrainerConfig, {"dataset": str(d)})


def test_a_switch_takes_no_value_and_an_unset_flag_overrides_nothing() -> None:
    args = build_parser().parse_args(["train", "--dataset", "d", "--keep-best", "--eval-every", "10"])
    assert TRAIN_FLAGS.given(args) == {"dataset": "d", "keep_best": True, "eval_every": "10"}
    args = build_parser().parse_args(["reward", "train", "--labels", "l", "--permute-peds"])
    assert REWARD_FLAGS.given(args) == {"labels": "l", "permute_peds": True}


def test_a_bad_value_names_the_field_and_its_flag(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from services.cli.cmd_reward import run_reward

    args = build_parser().parse_args(["reward", "relabel", "--dataset", str(_dataset(tmp_path)), "--out", str(tmp_path / "o")])
    assert run_reward(args) == 2
    assert capsys.readouterr().out.strip() == "splc reward relabel: reward_model (--model): needed unless column = hr"


@pytest.mark.parametrize("method", ["splc", "hpr", "rpr"])
def test_the_training_library_runs_the_reward_learners_settings(method: str) -> None:
    """The library's recipes have their own defaults (ensemble 3, patience None): a job runs the service's."""
    from adapters.learning.reward_training import RewardTrainConfig
    from services.reward_learner.service import RewardLearnerConfig

    service = RewardLearnerConfig(method=method)
    library = service.train_config()
    shared = {f.name for f in dataclasses.fields(RewardLearnerConfig)} & {f.name for f in dataclasses.fields(RewardTrainConfig)}
    assert shared >= {"ensemble", "steps", "batch_size", "heldout_fraction", "validation_fraction", "selection", "patience", "seed"}
    taken = {n: getattr(library, n) for n in shared - {"model", "lr", "weight_decay", "patience", "early_stop_accuracy"}}  # None/"": the recipe's
    assert taken == {n: getattr(service, n) for n in taken}
    assert library.ensemble == 1 != RewardTrainConfig().ensemble
    assert (library.patience, library.early_stop_accuracy, library.num_threads) == (None, None, None)  # the service's 0 is the library's None
    assert library.model == ("pt" if method == "splc" else "mlp") and library.mixup == (method == "rpr")
    tuned = RewardLearnerConfig(method=method, patience=5, validation_fraction=0.1, selection="validation", threads=2, lr=1e-3, model="pt",
                                early_stop_accuracy=0.968).train_config()
    assert (tuned.patience, tuned.early_stop_accuracy, tuned.num_threads, tuned.lr, tuned.model) == (5, 0.968, 2, 1e-3, "pt")


def test_building_the_splc_parser_does_not_import_torch() -> None:
    code = "import sys; from services.cli.main import build_parser; build_parser(); print('torch' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO, check=True)
    assert out.stdout.strip() == "False"


def test_the_main_jobs_policy_learns_on_the_trackers_view_by_default() -> None:
    # Issue 19: the main job's policy is the one a robot can drive; --perception truth trains on the recorded view.
    import inspect

    from services.jobs.pipeline import pipeline
    from services.jobs.sizes import pipeline_perception

    # unset: the world's default, the tracker's replayed view in the reference world, the augmentation elsewhere
    assert build_parser().parse_args(["pipeline"]).perception == ""
    assert inspect.signature(pipeline).parameters["perception"].default == ""
    assert pipeline_perception("reference") == "tracker-replay"
    assert pipeline_perception("turtlebot4") == pipeline_perception("paper") == "tracker"
    assert build_parser().parse_args(["pipeline", "--perception", "truth"]).perception == "truth"


@pytest.mark.parametrize("algo, field, pipeline_lr, own_default", [
    ("iql", "actor_lr", 1e-3, 3e-4), ("td3bc", "actor_lr", 3e-4, 3e-4), ("cql", "policy_lr", 3e-5, 3e-5)])
def test_the_pipelines_iql_actor_learns_at_1e3_and_the_trainers_default_is_corls(algo: str, field: str, pipeline_lr: float,
                                                                                  own_default: float) -> None:
    # The pipeline's IQL departs from CORL's actor rate (sizes.ACTOR_LR); a bare `splc train` keeps CORL's, and
    # --actor-lr reaches the algorithm's own name for its policy's rate (CQL: policy_lr).
    from services.jobs.sizes import SIZES
    from services.trainer.service import TrainerConfig

    for size in SIZES.values():
        assert getattr(size.rl_config("splc", algo), field) == pytest.approx(pipeline_lr)
        assert getattr(size.rl_config("hr", algo), field) == pytest.approx(pipeline_lr)  # HR gets the same recipe
    assert getattr(TrainerConfig(algo=algo).rl_config(), field) == pytest.approx(own_default)
    assert getattr(TrainerConfig(algo=algo, actor_lr=5e-4).rl_config(), field) == pytest.approx(5e-4)


@pytest.mark.parametrize("algo, pipeline_ln", [("iql", False), ("cql", False), ("td3bc", True)])
def test_the_pipelines_td3bc_critics_have_layer_norm_and_a_bare_trainer_has_corls(algo: str, pipeline_ln: bool) -> None:
    # sizes.CRITIC_LAYER_NORM: TD3+BC's DeepSets critics diverged without it; `splc train` keeps CORL's plain heads
    # unless --critic-layer-norm, and the flag reaches the Q heads.
    import torch

    from adapters.learning.offline_rl.registry import make_agent
    from services.jobs.sizes import SIZES
    from services.trainer.service import TrainerConfig

    for size in SIZES.values():
        assert size.rl_config("splc", algo).critic_layer_norm is pipeline_ln
        assert size.rl_config("hr", algo).critic_layer_norm is pipeline_ln
    assert TrainerConfig(algo=algo).rl_config().critic_layer_norm is False
    cfg = TrainerConfig(algo=algo, encoder="mlp", critic_layer_norm=True).rl_config()
    agent = make_agent(algo, cfg)
    assert any(isinstance(m, torch.nn.LayerNorm) for m in agent.qf.q1.rest)
