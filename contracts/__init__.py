"""Message contracts of the SPLC bus: immutable, versioned, msgpack on the wire.

Importing this package must stay cheap (no torch, no zenoh).
"""
from contracts._base import MAX_BYTES, REGISTRY, Contract, ContractError, contract, peek_header
from contracts._fields import Arr, F, Qos
from contracts._jsonschema import json_schema
from contracts import keys
from contracts.system import ArtifactAnnounced, ArtifactChunk, Blob, JobFinished, ServiceStatus
from contracts.robot import LaserScan, NavGoal, Odometry, Pedestrians, StopCommand, VelocityCommand
from contracts.control import PolicyAction
from contracts.preferences import LabelSetFinished, PreferenceQuery
from contracts.sim import ActionBatch, EpisodeEvent, EvaluationFinished, RunFinished, RunRequest, TransitionBatch, WorldsState

__all__ = [
    "MAX_BYTES",
    "REGISTRY", "Contract", "ContractError", "contract", "peek_header", "Arr", "F", "Qos",
    "json_schema", "keys", "ArtifactAnnounced", "ArtifactChunk", "Blob", "JobFinished", "ServiceStatus",
    "LaserScan", "NavGoal", "Odometry", "Pedestrians", "StopCommand", "VelocityCommand", "PolicyAction",
    "LabelSetFinished", "PreferenceQuery", "ActionBatch", "EpisodeEvent", "EvaluationFinished", "RunFinished", "RunRequest", "TransitionBatch", "WorldsState",
]
