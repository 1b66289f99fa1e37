"""On-robot control streams: the navigation policy's raw action, before the safety governor."""
from __future__ import annotations

from typing import Annotated

import numpy as np

from contracts._base import Contract, contract
from contracts._fields import Arr, F, Qos


@contract("splc.PolicyAction", version=1, stream="policy/action", qos=Qos.LATEST, max_bytes=4096)
class PolicyAction(Contract):
    """A policy's action in its own units; the actuation service converts, limits and sends it (or not)."""

    stamp_ns: Annotated[int, F(unit="ns", ge=0, doc="when the action was computed")]
    kinematics: Annotated[str, F(choices=("holonomic", "unicycle"),
                                 doc="holonomic: action = (vx, vy) in the odom frame; unicycle: action = (v, omega)")]
    action: Annotated[np.ndarray, Arr("float64", (2,), doc="holonomic (vx, vy) m/s, each in [-1, 1]; "
                                                         "unicycle (v m/s in [0, 1], omega rad/s in [-1, 1]); "
                                                         "out-of-range values are clipped by the receiver")]
    perception_stamp_ns: Annotated[int, F(unit="ns", ge=0, doc="stamp of the pedestrian estimate the action used")]
    policy: Annotated[str, F(doc="which policy: goal, a checkpoint file name, or artifact:<sha256 prefix>")]
