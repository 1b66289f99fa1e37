"""Trains a navigation policy offline; periodic evaluation episodes run through a simulator over the bus.

With ``eval_every`` > 0 the trainer pauses every ``eval_every`` steps, sends a
RunRequest for ``eval_episodes`` episodes (seeds 22000 + k, disjoint from the
dataset, as the reference's periodic evaluation) to a simulator serving
requests on ``eval_robot``, answers its WorldsState messages with the current
actor, and logs the success rate. The final policy is ``out_dir/policy.pt``,
announced as an artifact, with ``history.json``.

With ``keep_best`` every periodic evaluation replays the same seeds (22000 to
22000 + eval_episodes - 1, never the test cases 1000-1499), ``policy.pt`` is the
state of the best one (``BestPolicy``) and ``policy_last.pt`` the last state.

Every ``resume_every`` steps the trainer writes ``out_dir/resume.pt``
(``offline_rl.resume``); a job started again with the same config and data, in
the same ``out_dir``, continues from there (``splc pipeline --resume`` does), and
the file is removed once the policy is written.
"""
from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from adapters.dataset_store import META_FILE, is_dataset, reward_columns
from adapters.learning.resume_file import RESUME_FILE
from services.runtime.job_service import JobConfig, JobService
from services.perceive.service import VIEW as TRACKER_VIEW
from services.runtime import ConfigError, opt
from services.sim.client import EpisodePlan, SimClient
from splc_domain.control import FEATURES, Policy
from splc_domain.control.action_frame import ACTION_FRAMES
from splc_domain.crowd import DEFAULT_PROFILE, PROFILES, TRAIN_EVAL_SEED_OFFSET, CrowdConfig, get_profile

if TYPE_CHECKING:  # torch is imported by the job, not by the config
    from adapters.learning.offline_rl.config import OfflineRLConfig

EVAL_SEED_START = TRAIN_EVAL_SEED_OFFSET  # the validation seeds (splc_domain.crowd.seeds), never the test cases
PERCEPTIONS = ("truth", "tracker", "tracker-replay")
"""What a policy can learn on (``TrainerConfig.perception``)."""
AUGMENTATION = {"truth": "truth", "tracker": "tracker", "tracker-replay": "truth"}
"""The training library's perception per trainer perception: tracker-replay's observations are the tracker's already."""
ALGOS = ("iql", "cql", "td3bc")
"""The offline RL algorithms a trainer runs (adapters.learning.offline_rl.registry has their agents)."""


@dataclasses.dataclass(frozen=True)
class TrainerConfig(JobConfig):
    dataset: str = ""
    """Dataset directory (relabelled datasets carry reward_<column>.npy)."""
    reward: str = "splc"
    """Reward column: env (the simulator's) or one the dataset was relabelled with: hr (handcrafted), hpr, rpr, human,
    splc (learned; the project's method), or any name given to ``splc reward relabel --column``."""
    algo: str = opt("iql", choices=ALGOS)
    """Offline RL algorithm (CORL defaults)."""
    encoder: str = opt("attention", choices=("attention", "deepsets", "mlp"))
    """Network encoder: the reference's per-pedestrian attention, a per-pedestrian MLP with mean pooling (DeepSets), or a plain MLP."""
    action_frame: str = opt("goal", choices=ACTION_FRAMES)
    """Frame of holonomic actions while learning: the observation's goal frame (rotated back on acting) or, as the reference, the world frame."""
    steps: int = opt(100_000, ge=1)
    """Gradient steps (the reference: 100,000)."""
    reward_scale: float = opt(1.0, gt=0.0)
    """Multiplies the reward column inside each update (CORL's reward_scale); the pipeline gives z-scored learned rewards 0.1."""
    batch_size: int = opt(256, ge=1)
    """Transitions per gradient step."""
    critic_layer_norm: bool = False
    """A LayerNorm after each hidden layer of the Q networks, as ReBRAC's critics (TD3+BC with LayerNorm critics): Q
    stays bounded at actions far from the data; off, CORL's plain MLP heads. The pipeline turns it on for TD3+BC, whose
    critics diverged without it (``services.jobs.sizes.CRITIC_LAYER_NORM``)."""
    normalize_obs: bool = False
    """Z-score the observations by the dataset's per-feature statistics (CORL's and the TD3+BC paper's default; off,
    the networks read raw features, as the reference's IQL)."""
    actor_lr: float = opt(0.0, ge=0.0, le=1.0)
    """Adam learning rate of the policy network (0: the algorithm's CORL default, 3e-4 for IQL and TD3+BC, 3e-5 for
    CQL, whose ``policy_lr`` it sets); the pipeline gives IQL 1e-3 (``services.jobs.sizes.ACTOR_LR``)."""
    seed: int = opt(0, ge=0)
    """Seed of initialisation and sampling (CPU runs are reproducible)."""
    device: str = "cpu"
    """Torch device (cpu, cuda)."""
    kinematics: str = opt("holonomic", choices=("holonomic", "unicycle"))
    """Action space of the dataset's robot."""
    perception: str = opt("truth", choices=PERCEPTIONS)
    """What the policy reads in training: the recorded observations; the robot's view of them (tracker: pedestrians
    dropped as the leg tracker misses them by distance, track noise; docs/robot.md); or the leg tracker's own tracks of
    the replayed episodes (tracker-replay: the dataset's ``tracker`` view, ``splc perceive``). Rewards stay the ground
    truth's."""
    privileged_critic: bool = False
    """With perception tracker, only the actor reads the tracker's view and the critics (training only) read the true
    states (an asymmetric actor-critic); off, every network reads that view. On measured worse (docs/robot.md)."""
    sensor_degradation: float = opt(0.0, ge=0.0, le=1.0)
    """With perception tracker, each training sample's LiDAR is drawn between the default (0) and this share of the way
    to a degraded one (1: 0.03 m range noise, 10% of beams dropped), its misses and track errors interpolated between
    the two measured models, so the policy does not take one sensor's quality for granted (docs/robot.md)."""
    track_noise_scale: float = opt(1.0, ge=0.0, le=10.0)
    """With perception tracker, multiplies the track errors (position, velocity) the training observations get: 1 is
    the tracker as measured; more trains the policy under more noise than it will meet (docs/robot.md)."""
    eval_every: int = opt(0, ge=0)
    """Run evaluation episodes every this many steps (0: none)."""
    eval_episodes: int = opt(20, ge=1)
    """Episodes per periodic evaluation (the reference: 20)."""
    eval_robot: str = "train0"
    """World group of the simulator serving the periodic evaluations."""
    keep_best: bool = False
    """Keep the checkpoint of the best periodic evaluation as policy.pt (the last as policy_last.pt);
    the evaluations then replay the same validation seeds so that they compare. Needs eval_every > 0."""
    eval_profile: str = opt(DEFAULT_PROFILE, choices=tuple(PROFILES))
    """World profile of the periodic evaluations."""
    eval_perception: str = opt("truth", choices=("truth", "tracker"))
    """What the policy reads in the periodic evaluations (and so what ``keep_best`` chooses on): the simulator's
    pedestrians, or the leg tracker's tracks from simulated LiDAR scans, as on the robot (``splc evaluate --perception
    tracker``; several times slower per episode)."""
    threads: int = opt(0, ge=0)
    """CPU threads for torch (0: torch's default, all cores); ``splc compare`` with several workers sets 1 each."""
    resume_every: int = opt(5000, ge=0)
    """Steps between resume points in ``out_dir/resume.pt`` (0: none; written at log steps, every 100, after that
    step's evaluation, and at the last step). A job started again with the same config and data continues from the last
    one. Asked to stop (SIGTERM), the training goes on to its next log step and writes a point there; a kill loses at
    most this many steps. The last step's point stays once the policy is written (a few MB): a job started again after
    its end, by a driver that died before it logged the step, writes the same policy without training."""

    def validate(self) -> None:
        if not self.dataset or not is_dataset(self.dataset):
            raise ConfigError(f"dataset: {self.dataset!r} is not a dataset directory")
        columns = reward_columns(self.dataset)
        if self.reward not in columns:
            raise ConfigError(f"reward: {self.dataset} has no reward column {self.reward!r} (has: {', '.join(columns)}; "
                              "`splc reward relabel --column NAME` adds one)")
        if self.perception == "tracker-replay" and TRACKER_VIEW not in _meta(self.dataset).get("observation_views", {}):
            raise ConfigError(f"perception: tracker-replay reads the dataset's {TRACKER_VIEW!r} view, which {self.dataset} "
                              "lacks (`splc perceive --dataset D --out D` adds it)")
        if self.keep_best and not self.eval_every:
            raise ConfigError("keep_best: needs periodic evaluations (eval_every > 0) to choose from")

    def rl_config(self) -> "OfflineRLConfig":
        """The algorithm's config of this job (the one place a trainer setting becomes a library setting)."""
        from adapters.learning.offline_rl.registry import make_config

        world = get_profile(self.eval_profile)  # the dataset's world: its robot's actions and its crowd's size
        lr = {("policy_lr" if self.algo == "cql" else "actor_lr"): self.actor_lr} if self.actor_lr else {}
        return make_config(self.algo, **lr, encoder=self.encoder, batch_size=self.batch_size,
                           normalize_obs=self.normalize_obs, critic_layer_norm=self.critic_layer_norm, seed=self.seed, device=self.device,
                           kinematics=self.kinematics, max_steps=self.steps, action_frame=self.action_frame,
                           reward_scale=self.reward_scale, perception=AUGMENTATION[self.perception],
                           world_profile=self.eval_profile,
                           privileged_critic=self.privileged_critic, sensor_degradation=self.sensor_degradation,
                           track_noise_scale=self.track_noise_scale,
                           obs_dim=world.obs_dim, num_peds=world.num_peds)


def _meta(dataset: str) -> dict[str, Any]:
    """A dataset's meta.json, read without the dataset store (a config stays light to build)."""
    try:
        meta = json.loads((Path(dataset) / META_FILE).read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise ConfigError(f"dataset: {dataset}/meta.json is unreadable ({exc})") from None
    return meta if isinstance(meta, dict) else {}


class PeriodicEvaluator:
    """Evaluation episodes through a simulator serving requests on ``robot`` (:class:`SimClient`), in ``world``."""

    def __init__(self, service: "TrainerService", robot: str, world: CrowdConfig, same_seeds: bool = False,
                 perception: str = "truth") -> None:
        self.log = service.log
        self.sim = SimClient(service.bus, robot, world, run_prefix="train-eval")
        self.same_seeds = same_seeds
        self.world, self.perception = world, perception

    def __call__(self, policy: Policy, index: int, episodes: int, timeout_s: float = 300) -> dict[str, Any]:
        """Evaluation number ``index`` (0, 1, ...): its seeds follow from the index, so a resumed run replays the
        seeds an uninterrupted one would (the same ones every time with ``same_seeds``)."""
        if not self.sim.wait_for_simulator(5.0):
            return {"skipped": 1.0}
        seed_start = EVAL_SEED_START + (0 if self.same_seeds else index * episodes)
        observe = None
        if self.perception == "tracker":  # the policy on the leg tracker's tracks, as the evaluator's --perception tracker
            from services.evaluator.perception import TrackedPerception  # scipy, filterpy: only when tracking

            observe = TrackedPerception(self.world, policy.obs_dim // FEATURES).observe  # fresh trackers each time
        result = self.sim.run(policy, EpisodePlan("custom", episodes, seed_start), worlds=episodes, timeout_s=timeout_s,
                              observe=observe, lidar=observe is not None)
        if not result.traces:
            return {"skipped": 1.0}
        if not result.complete:
            self.log.warning("evaluation %d: %d of %d episodes traced within %.0f s; scoring those",
                             index, len(result.traces), episodes, timeout_s)
        m = result.summary()
        return {k: m[k] for k in ("success", "collision", "timeout", "nav_time_s", "return")}


class TrainerService(JobService):
    """Offline RL training of a navigation policy."""

    kind = "trainer"
    Config = TrainerConfig
    artifact_kind = "policy"

    def work(self) -> tuple[dict[str, str], dict[str, float]]:
        from adapters import dataset_store
        from adapters.learning.offline_rl.checkpoint import save_checkpoint
        from adapters.learning.offline_rl.registry import agent_classes
        from adapters.learning.offline_rl.resume import ResumeFile, data_fingerprint
        from adapters.learning.offline_rl.train import BestPolicy, train

        cfg: TrainerConfig = self.config  # type: ignore[assignment]
        if cfg.threads:
            import torch

            torch.set_num_threads(cfg.threads)
        data = dataset_store.load(cfg.dataset)
        rewards = np.asarray(data.reward_column(cfg.reward), dtype=np.float32)
        arrays = data.arrays
        if cfg.perception == "tracker-replay":  # the policy reads what the tracker made of the recorded episodes
            arrays = {**arrays, **data.observation_view(TRACKER_VIEW)}
        rl = cfg.rl_config()
        # The train-sim runs the eval_profile's world; the client checks that, and takes its dt from it.
        evaluator = PeriodicEvaluator(self, cfg.eval_robot, get_profile(cfg.eval_profile), same_seeds=cfg.keep_best,
                                      perception=cfg.eval_perception) \
            if cfg.eval_every else None
        best = BestPolicy() if cfg.keep_best else None
        from tqdm import tqdm

        bar = tqdm(total=cfg.steps, desc=f"{cfg.reward}-{cfg.algo}", unit="step", mininterval=2.0)
        out = Path(cfg.out_dir)
        resume = None
        if cfg.resume_every:
            def on_load(step: int, note: str) -> None:
                if note:
                    self.log.warning("starting afresh: %s", note)
                elif step:
                    self.log.info("resumed at step %d of %d", step, cfg.steps)
                    bar.reset()  # restart the clock; from ``initial`` the rate counts this run's steps only
                    bar.initial = bar.n = bar.last_print_n = step

            # Everything that decides the numbers besides the data: the algorithm's config and the evaluations.
            run_config = {"algo": cfg.algo, **dataclasses.asdict(rl), "eval_every": cfg.eval_every,
                          "eval_episodes": cfg.eval_episodes, "keep_best": cfg.keep_best, "eval_profile": cfg.eval_profile,
                          "eval_perception": cfg.eval_perception}
            resume = ResumeFile(out / RESUME_FILE, cfg.resume_every, run_config, data_fingerprint(arrays, rewards), on_load)

        diverged: list[int] = []  # the first step whose mean Q passed the bound (train.q_value_bound)

        def progress(step: int, record: dict[str, Any]) -> None:
            if "eval" in record:
                e = record["eval"]
                self.log.info("step %d: eval success %.2f collision %.2f", step, e.get("success", float("nan")), e.get("collision", float("nan")))
                return
            if "q_over_bound" in record and not diverged:
                diverged.append(step)
                q = record.get(agent_classes()[cfg.algo].q_stat, float("nan"))
                self.log.warning("step %d: the critic's mean Q (%.4g) is past the largest any policy can have on this "
                                 "reward, max|r|/(1 - gamma) = %.4g: the critic is diverging and its policy is not to be "
                                 "trusted (history.json marks every such step)", step, q, record["q_over_bound"])
            bar.n = step
            bar.set_postfix({k: f"{v:.3g}" for k, v in record.items() if k.endswith("loss")}, refresh=False)
            bar.refresh()
            self.message = f"step {step}/{cfg.steps} ({record.get('steps_per_s', 0):.0f} steps/s)"

        def periodic(policy: Policy, step: int) -> dict[str, Any]:
            assert evaluator is not None
            return evaluator(policy, -(-step // cfg.eval_every) - 1, cfg.eval_episodes)  # evaluations run at multiples of eval_every and the last step

        t0 = time.perf_counter()
        agent, history = train(cfg.algo, arrays, rewards, rl, cfg.steps, progress=progress,
                               evaluate=periodic if evaluator else None, eval_every=cfg.eval_every, best=best,
                               should_stop=self.stopping.is_set, resume=resume)
        bar.close()
        wall = time.perf_counter() - t0
        extra = {"reward": cfg.reward, "dataset": data.meta.get("content_sha256", ""), "steps": cfg.steps, "seed": cfg.seed}
        selected: dict[str, float] = {}
        if best is not None:
            save_checkpoint(out / "policy_last.pt", agent, extra)
            if best.state is not None:  # no evaluation answered: policy.pt is the last state
                agent.load_state_dict(best.state)
                selected = {"selected_step": float(best.step or 0), "selected_success": float(best.record["success"])}
                history["selected"] = [best.record]
                self.log.info("keeping step %d (validation success %.3f)", best.step, best.record["success"])
        ckpt = save_checkpoint(out / "policy.pt", agent, {**extra, **selected})
        (out / "history.json").write_text(json.dumps(history, indent=1, default=float))
        last = history["train"][-1] if history["train"] else {}
        resumed = resume.resumed_from if resume is not None else 0
        return {"policy": str(ckpt), "history": str(out / "history.json")}, {
            "steps": float(cfg.steps), "train_s": wall, "steps_per_s": (cfg.steps - resumed) / max(wall, 1e-9),
            "resumed_from_step": float(resumed), **({"q_over_bound_step": float(diverged[0])} if diverged else {}),
            **{k: float(v) for k, v in last.items() if isinstance(v, (int, float))}, **selected}
