"""Answers every WorldsState with the behaviour policy's ActionBatch (lockstep)."""
from __future__ import annotations

import dataclasses
import time

from adapters.bus import Received
from contracts import ActionBatch, WorldsState, keys
from services.runtime import Service, opt
from services.sim.client import policy_input
from services.sim.world_options import WorldOptions, config_id
from splc_domain.crowd import OrcaPolicy
from splc_domain.crowd.behaviour import BEHAVIOUR_PRESETS


@dataclasses.dataclass(frozen=True)
class BehaviourConfig(WorldOptions):
    noise_std: float = opt(BEHAVIOUR_PRESETS["reference"]["noise_std"], ge=0)
    """Std of the Gaussian noise added to each action component before clamping (default: the reference's)."""
    safety_space: float = opt(BEHAVIOUR_PRESETS["reference"]["safety_space"], ge=0)
    """Extra radius in the robot's ORCA, m (default: the reference dataset's)."""


class BehaviourService(Service[BehaviourConfig]):
    """ORCA robot with Gaussian action noise, as the reference dataset was made."""

    kind = "behaviour"
    Config = BehaviourConfig

    def setup(self) -> None:
        cfg = self.config
        world = cfg.crowd_config()
        self.expected_id = config_id(world)
        self.policy = OrcaPolicy(world, cfg.noise_std, cfg.safety_space,
                                 f"behaviour-orca(noise={cfg.noise_std},safety={cfg.safety_space})")
        self.answered = 0
        self.mismatched = 0
        self.pub = self.bus.publisher(ActionBatch, keys.stream(cfg.robot, ActionBatch.STREAM))
        self.bus.subscribe(WorldsState, keys.stream(cfg.robot, WorldsState.STREAM), self.on_state)

    def on_state(self, r: Received[WorldsState]) -> None:
        s = r.msg
        if s.config_id != self.expected_id:
            self.mismatched += 1
            self.bus.ratelog.warning("config", "world config %s differs from mine (%s): check both use the same profile",
                                     s.config_id, self.expected_id)
            return
        self.pub.publish(ActionBatch(tick=s.tick, stamp_ns=time.time_ns(), slots=s.slots, actions=self.policy.act(policy_input(s)),
                                     source=self.policy.name))
        self.answered += 1

    def detail(self) -> dict[str, float]:
        return {"answered": float(getattr(self, "answered", 0)), "config_mismatch": float(getattr(self, "mismatched", 0))}
