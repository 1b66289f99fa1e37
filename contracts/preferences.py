"""Preference streams: labelled queries (a recording of them is the preference dataset)."""
from __future__ import annotations

from typing import Annotated

import numpy as np

from contracts._base import Contract, contract
from contracts._fields import Arr, F, Qos


@contract("splc.PreferenceQuery", version=1, stream="preferences/queries", qos=Qos.LOSSLESS)
class PreferenceQuery(Contract):
    """Two trajectory segments of one dataset and the label y = (P(segment 0 preferred), P(segment 1 preferred))."""

    index: Annotated[int, F(ge=0, doc="query number within the label set")]
    label_set: Annotated[str, F(doc="id of the label set (method, dataset, seed)")]
    method: Annotated[str, F(choices=("splc", "hpr", "human"))]
    dataset: Annotated[str, F(doc="id of the dataset the rows index into")]
    start0: Annotated[int, F(ge=0, doc="dataset row of segment 0's first step")]
    start1: Annotated[int, F(ge=0, doc="dataset row of segment 1's first step")]
    episode0: Annotated[int, F(ge=0)]
    episode1: Annotated[int, F(ge=0)]
    obs0: Annotated[np.ndarray, Arr("float32", (None, None), doc="L observations of segment 0")]
    act0: Annotated[np.ndarray, Arr("float32", (None, 2))]
    obs1: Annotated[np.ndarray, Arr("float32", (None, None))]
    act1: Annotated[np.ndarray, Arr("float32", (None, 2))]
    y0: Annotated[float, F(ge=0, le=1)]
    y1: Annotated[float, F(ge=0, le=1)]
    branch: Annotated[str, F(doc="which rule decided: collision, progress, final_distance, neutral, teacher, equal, human")]
    alpha: Annotated[float, F(ge=-1, le=1, doc="preference risk applied to the label")]
    features: Annotated[dict[str, float], F(doc="collided, goal progress (m) and risk exposure of both segments")]


@contract("splc.LabelSetFinished", version=1, stream="preferences/finished", qos=Qos.LOSSLESS)
class LabelSetFinished(Contract):
    """Every query of a label set has been published."""

    label_set: Annotated[str, F()]
    method: Annotated[str, F()]
    dataset: Annotated[str, F()]
    queries: Annotated[int, F(ge=0)]
    stats: Annotated[dict[str, float], F(doc="labels per branch, distribution of alpha, teacher flips, ...")]
