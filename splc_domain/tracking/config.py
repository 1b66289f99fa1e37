"""Settings of the LiDAR leg tracker, tuned for an RPLIDAR A1 (~1 deg, 360 beams).

Every length is in metres, every time in seconds. The defaults were tuned on
the circle-crossing crowd (6 ORCA pedestrians, gait legs of 0.12 m, scans
every 0.25 s) with ``services.bench.tracker_bench``; see each field for why it
has its value. Invalid values raise ``ValueError`` naming the field.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields


@dataclass(frozen=True, slots=True)
class TrackerConfig:
    """Detection, pairing, Kalman and track-management parameters."""

    # --- segmentation --------------------------------------------------------
    #: Break a cluster where consecutive points are farther apart than this.
    #: 0.13 m is angusleigh/leg_tracker's value; at 1 deg it keeps the 2-4
    #: points of a leg at 1-3 m together (beam spacing 0.017-0.052 m).
    jump_distance: float = 0.13
    #: Break a cluster when more than this many invalid (inf) beams lie
    #: between two points, however close the points are: a dropout that long
    #: means the sensor saw through, so the two sides are different objects.
    max_beam_gap: int = 2

    # --- leg candidates ------------------------------------------------------
    #: Fewer points than this cannot be told from noise. At 1 deg a 0.12 m leg
    #: has ~3.4 beams at 2 m and ~2.3 at 3 m, so 2 (not angusleigh's 3).
    min_points: int = 2
    #: More points than this is a wall or furniture (a leg at 0.3 m has ~23).
    max_points: int = 40
    #: Width (first-to-last point distance) of a single leg. The upper bound
    #: allows a 0.15 m leg plus noise and a trouser edge.
    leg_min_width: float = 0.0
    leg_max_width: float = 0.22
    #: Two legs side by side can merge into one cluster (their ~0.08 m gap
    #: is below ``jump_distance`` and spans <= ``max_beam_gap`` beams, i.e.
    #: beyond ~2.5 m); such a cluster of width up to this is one person by
    #: itself. Side-by-side legs span at most 0.2 + 0.12 = 0.32 m (measured in
    #: the crowd bench: <= 0.32); 0.36 keeps a 0.5 m round body out even when
    #: noise splits an edge point off it.
    blob_max_width: float = 0.36
    #: RMS distance of the points from their best line, as a fraction of the
    #: width, below which a cluster of >= ``shape_min_points`` is a straight
    #: wall piece and rejected. Measured at 1 deg / 0.01 m noise: legs at
    #: 0.4-1.5 m have 0.04-0.13 (1st percentile 0.06), a 0.3 m wall piece
    #: 0.03-0.05, but a 0.1-0.2 m wall piece 0.04-0.19: noise makes short
    #: straight pieces look curved, so at this resolution the test only
    #: removes the flat pieces long enough to pass for a two-leg blob. It
    #: also drops many close-range two-leg blobs (which are fairly straight,
    #: median 0.017): a missed scan the tracker coasts over, a price paid so
    #: that wall pieces do not become people.
    min_curvature_ratio: float = 0.03
    #: Fitted circle radius bounds for leg-sized clusters with >=
    #: ``shape_min_points`` (algebraic circle fit, whose centre must lie
    #: behind the points): legs fit 0.03-0.10 m, long straight pieces huge
    #: radii. Short noisy wall pieces also fit small radii (see above).
    min_fit_radius: float = 0.02
    max_fit_radius: float = 0.25
    #: Shape tests need this many points; below it only size is checked,
    #: because 2-4 noisy points (0.01 m noise) say nothing about curvature.
    shape_min_points: int = 5
    #: A scanner sees only the near arc of a leg, so the point mean lies
    #: ~pi/4 * r in front of the centre; this is added along the viewing ray.
    leg_center_offset: float = 0.045

    # --- pairing -------------------------------------------------------------
    #: Two legs of one person: hips 0.2 m apart plus up to 2 x 0.25 m swing.
    pair_max_distance: float = 0.7
    #: A leg within this distance of a track's predicted position is claimed by
    #: the nearest such track, and two legs claimed by different tracks are
    #: never paired (legs are <= ~0.3 m from the body centre, bodies ~0.6 m
    #: apart). 0 disables the track guidance.
    leg_claim_radius: float = 0.45
    #: A leg left without a partner may pair with a *fragment*, a cluster of
    #: fewer than ``min_points`` points (the sliver of a leg half hidden
    #: behind the other one, ~1/3 of unpaired legs at 1 deg), at most this far
    #: away. Fragments never make an observation on their own. 0 disables.
    fragment_pair_distance: float = 0.5
    #: A leg left without a partner still counts as a person observation (its
    #: partner being occluded), but only for updating an existing track: it is
    #: too ambiguous to start one unless this is True.
    single_leg_starts_track: bool = False
    #: Extra measurement noise factor for a single leg (the body centre can be
    #: up to ~0.27 m from one leg) and for a two-leg blob.
    single_leg_noise_scale: float = 4.0
    blob_noise_scale: float = 1.0

    # --- Kalman filter (constant velocity, odom frame) -----------------------
    #: Process noise: std of the (piecewise constant, white) acceleration in
    #: m/s^2. Bench sweep: 0.5-0.8 are equally good; 1.5+ makes velocities
    #: noisy (the leg midpoint jitters) and 0.3 lags behind ORCA walkers,
    #: whose velocity changes in steps.
    accel_std: float = 0.6
    #: Observation std of a two-leg person position (leg midpoint). Measured
    #: error of pair midpoints is ~0.03 m RMS, but 0.04 narrows the gate so
    #: much that abrupt turns split tracks; 0.06 was best in the sweep.
    measurement_std: float = 0.06
    #: Initial std of the velocity of a new track: walkers move up to ~1.4 m/s.
    initial_velocity_std: float = 1.0

    # --- association ---------------------------------------------------------
    #: Squared Mahalanobis gate (chi^2, 2 dof): 11.8 is the 99.73 % (3 sigma)
    #: quantile. The constant-velocity prediction already moves a track the
    #: ~0.25 m a walker covers between 4 Hz scans; the gate only has to admit
    #: the change of velocity. A new track (velocity std 1 m/s) has a 3 sigma
    #: gate of ~0.8 m at its second scan, so it is found again while walking.
    gate_chi2: float = 11.8
    #: Hard Euclidean gate as well: never associate across more than this,
    #: whatever a coasting track's covariance says.
    max_association_distance: float = 1.0

    # --- track management ----------------------------------------------------
    #: An unmatched observation this close to a live track does not start a
    #: new one: it is the other leg or a fragment of that person (bodies are
    #: ~0.6 m across, so a second person cannot stand that close).
    min_new_track_distance: float = 0.5
    #: Confirm a tentative track after M hits within its first N scans (and
    #: drop it as soon as it can no longer make it). 2 of 3 confirms at the
    #: second scan (0.25 s at 4 Hz); 3 of 4 doubled the misses in the bench.
    confirm_hits: int = 2
    confirm_window: int = 3
    #: Delete a confirmed track after this long without an observation. 1.5 s
    #: bridges a person hidden behind another (1.0 s gave 2.5x the ID switches
    #: in the bench). Consumers that must not act on stale estimates can use
    #: ``Track.last_seen_s``.
    max_coast_s: float = 1.5
    #: ... or when its position std (largest axis) exceeds this.
    max_position_std: float = 0.6
    #: Largest plausible gap between scans; a longer gap (or a stamp going
    #: backwards) resets the tracker instead of extrapolating.
    max_dt_s: float = 2.0

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            # Annotations are strings here (postponed evaluation).
            if f.type == "bool":
                if not isinstance(value, bool):
                    raise ValueError(f"{f.name} must be a bool, got {value!r}")
            elif f.type == "int":
                if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                    raise ValueError(f"{f.name} must be an int >= 0, got {value!r}")
            elif (isinstance(value, bool) or not isinstance(value, int | float)
                  or not math.isfinite(value) or value < 0):
                raise ValueError(f"{f.name} must be a finite number >= 0, got {value!r}")
        positive = ("jump_distance", "leg_max_width", "blob_max_width", "pair_max_distance", "accel_std",
                    "measurement_std", "initial_velocity_std", "gate_chi2", "max_association_distance",
                    "max_coast_s", "max_position_std", "max_dt_s", "max_fit_radius",
                    "single_leg_noise_scale", "blob_noise_scale", "confirm_hits", "min_points")
        for name in positive:
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)!r}")
        if self.max_points < self.min_points:
            raise ValueError(f"max_points must be >= min_points ({self.min_points}), got {self.max_points}")
        if self.leg_min_width >= self.leg_max_width:
            raise ValueError(f"leg_min_width must be < leg_max_width, got {self.leg_min_width}")
        if self.blob_max_width < self.leg_max_width:
            raise ValueError(f"blob_max_width must be >= leg_max_width, got {self.blob_max_width}")
        if self.min_fit_radius >= self.max_fit_radius:
            raise ValueError(f"min_fit_radius must be < max_fit_radius, got {self.min_fit_radius}")
        if self.shape_min_points < 3:
            raise ValueError(f"shape_min_points must be >= 3 (a circle needs 3 points), got {self.shape_min_points}")
        if self.confirm_window < self.confirm_hits:
            raise ValueError(f"confirm_window must be >= confirm_hits ({self.confirm_hits}), got {self.confirm_window}")
