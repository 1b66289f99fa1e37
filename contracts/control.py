"""On-robot control streams: the navigation policy's raw action, before the safety governor."""
from __future__ import annotations

from typing import Annotated

import numpy as np

from contracts._base import Contract, contract
from contracts._fields import Arr, F, Qos


@contract("splc.PolicyAction", version=2, stream="policy/action", qos=Qos.LATEST, max_bytes=4096)
class PolicyAction(Contract):
    """A policy's action in its own units; the actuation service converts, limits and sends it (or not).
    v2: the policy's action box (``action_high``), so that the base scales what the policy's world meant."""

    stamp_ns: Annotated[int, F(unit="ns", ge=0, doc="when the action was computed")]
    kinematics: Annotated[str, F(choices=("holonomic", "unicycle"),
                                 doc="holonomic: action = (vx, vy) in the odom frame; unicycle: action = (v, omega)")]
    action: Annotated[np.ndarray, Arr("float64", (2,), doc="holonomic (vx, vy) m/s, each in [-high, high]; "
                                                         "unicycle (v m/s in [0, high[0]], omega rad/s in "
                                                         "[-high[1], high[1]]); out-of-range values are clipped "
                                                         "by the receiver")]
    action_high: Annotated[np.ndarray, Arr("float64", (2,), ge=0.01, le=10.0, doc="the largest action per component in the policy's "
                                                              "training world (m/s, or m/s and rad/s): (1, 1) in "
                                                              "the reference and paper worlds, (0.306, 1.9) in "
                                                              "the TurtleBot 4's")]
    perception_stamp_ns: Annotated[int, F(unit="ns", ge=0, doc="stamp of the pedestrian estimate the action used")]
    policy: Annotated[str, F(doc="which policy: goal, a checkpoint file name, or artifact:<sha256 prefix>")]
