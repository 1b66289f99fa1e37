"""LiDAR leg tracker: 2-D scans -> leg clusters -> people -> Kalman tracks in odom.

Pure numpy/scipy/filterpy, no I/O. Entry point::

    tracker = LegTracker(TrackerConfig())
    tracks = tracker.update(ranges, angle_min, angle_increment, range_min, range_max,
                            robot_pose=(x, y, yaw), stamp_s=t)

See :mod:`.tracker` for the per-scan pipeline and :class:`TrackerConfig` for
every threshold and why it has its value.
"""

from .association import GATED_COST, associate, mahalanobis_sq
from .config import TrackerConfig
from .features import BLOB, LEG, REJECT, ClusterFeatures, classify, cluster_features, features_of, object_centres
from .pairing import ObsKind, PersonObservation, claim_legs, pair_legs, people_from_legs, to_odom
from .segmentation import Clusters, ScanPoints, cluster_runs, scan_to_points, segment
from .detection import LegDetections, detect, detect_legs, observations
from .tracker import LegTracker, Track

__all__ = [
    "BLOB", "GATED_COST", "LEG", "REJECT", "ClusterFeatures", "Clusters", "LegDetections", "LegTracker", "ObsKind",
    "PersonObservation", "ScanPoints", "Track", "TrackerConfig", "associate", "classify", "cluster_features",
    "claim_legs", "cluster_runs", "detect", "detect_legs", "features_of", "observations", "mahalanobis_sq", "object_centres", "pair_legs",
    "people_from_legs", "scan_to_points", "segment", "to_odom",
]
