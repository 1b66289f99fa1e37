"""Static scene geometry for the simulator: walls and obstacles in a pymunk space.

A scene is described by a plain list of frozen specs (:class:`WallSpec`,
:class:`PolygonSpec`, :class:`CircleSpec`) in world coordinates (metres, x/y
of the world frame). :class:`StaticScene` turns them into pymunk shapes on the
space's static body and answers two kinds of question:

* contact: does a disc of radius ``r`` at ``p`` (a robot or a pedestrian)
  touch any static shape? (:meth:`StaticScene.touches`,
  :meth:`StaticScene.touches_many`)
* ray casting for the simulated LiDAR: how far along a ray is the first static
  surface? (:meth:`StaticScene.cast_rays`, built on ``segment_query_first``)

Every static shape carries the category :data:`STATIC_CATEGORY` and every query
filters on it. The scene's space may later be shared with moving bodies or
sensor shapes (pymunk 7 includes sensor shapes in all space queries), and the
filter keeps those out of contact checks and LiDAR returns.

An empty scene (e.g. the circle-crossing scenario) creates no space at all and
every query returns at once, so callers need no special case.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence, TypeAlias

import numpy as np
import pymunk

Point: TypeAlias = tuple[float, float]

#: Collision category bit of static scene geometry (bit 0 is left to pymunk's default).
STATIC_CATEGORY = 1 << 1
#: Shapes are put in this category; queries only see shapes of this category.
_SHAPE_FILTER = pymunk.ShapeFilter(categories=STATIC_CATEGORY)
_QUERY_FILTER = pymunk.ShapeFilter(mask=STATIC_CATEGORY)


@dataclass(frozen=True)
class WallSpec:
    """A straight wall from ``a`` to ``b``; ``thickness`` is its full width (m).

    It becomes a pymunk segment of radius ``thickness / 2``, i.e. a capsule:
    the faces lie ``thickness / 2`` either side of the centre line and the ends
    are rounded.
    """

    a: Point
    b: Point
    thickness: float = 0.1

    def __post_init__(self) -> None:
        if self.thickness < 0:
            raise ValueError(f"wall thickness must be >= 0, got {self.thickness}")


@dataclass(frozen=True)
class PolygonSpec:
    """A convex polygon obstacle, vertices in world coordinates (either winding).

    pymunk replaces a polygon by its convex hull without a word, so a
    non-convex outline (or a repeated/collinear vertex) is rejected here
    instead of silently growing: split such an obstacle into convex pieces.
    """

    vertices: tuple[Point, ...]

    def __post_init__(self) -> None:
        if len(self.vertices) < 3:
            raise ValueError("a polygon needs at least 3 vertices")


@dataclass(frozen=True)
class CircleSpec:
    """A round obstacle (pillar, bin) of ``radius`` at ``center``."""

    center: Point
    radius: float

    def __post_init__(self) -> None:
        if self.radius <= 0:
            raise ValueError(f"circle radius must be > 0, got {self.radius}")


ObstacleSpec: TypeAlias = WallSpec | PolygonSpec | CircleSpec


def _make_shape(body: pymunk.Body, spec: ObstacleSpec) -> pymunk.Shape:
    if isinstance(spec, WallSpec):
        return pymunk.Segment(body, spec.a, spec.b, spec.thickness / 2.0)
    if isinstance(spec, PolygonSpec):
        shape = pymunk.Poly(body, list(spec.vertices))
        if len(shape.get_vertices()) != len(spec.vertices):
            raise ValueError(f"polygon is not strictly convex: {spec.vertices}")
        return shape
    if isinstance(spec, CircleSpec):
        return pymunk.Circle(body, spec.radius, spec.center)
    raise TypeError(f"unknown obstacle spec {spec!r}")


class StaticScene:
    """Static walls and obstacles, queried through pymunk.

    Built once per episode from specs; the shapes never move, so pymunk's
    bounding-box tree is built once and every query afterwards is a lookup.
    """

    def __init__(self, specs: Sequence[ObstacleSpec] = ()) -> None:
        self.specs: tuple[ObstacleSpec, ...] = tuple(specs)
        self.space: pymunk.Space | None = None
        # Bounding circles of the shapes (centre (S,2), radius (S,)): the LiDAR
        # uses them in numpy to skip pymunk for beams that cannot hit anything.
        self.bound_xy = np.zeros((0, 2))
        self.bound_r = np.zeros(0)
        if not self.specs:
            return  # empty scene: no space, every query short-circuits
        space = pymunk.Space()
        shapes = [_make_shape(space.static_body, s) for s in self.specs]
        for shape in shapes:
            shape.filter = _SHAPE_FILTER
        space.add(*shapes)
        bbs = [shape.cache_bb() for shape in shapes]
        lo = np.array([(bb.left, bb.bottom) for bb in bbs])
        hi = np.array([(bb.right, bb.top) for bb in bbs])
        self.bound_xy = (lo + hi) / 2.0
        self.bound_r = np.linalg.norm(hi - lo, axis=1) / 2.0
        self.space = space

    @property
    def is_empty(self) -> bool:
        """True when the scene has no shapes (queries then cost nothing)."""
        return self.space is None

    def touches(self, p: Point | np.ndarray, r: float) -> bool:
        """Does a disc of radius ``r`` centred at ``p`` touch or overlap a static shape?

        A point query with ``max_distance = r`` is exactly a disc-overlap test
        (pymunk returns the signed distance from ``p`` to the shape's surface,
        negative inside), and it needs no temporary query shape.
        """
        if self.space is None:
            return False
        info = self.space.point_query_nearest((float(p[0]), float(p[1])), float(r), _QUERY_FILTER)
        return info is not None and info.distance <= r

    def touches_many(self, p: np.ndarray, r: np.ndarray | float) -> np.ndarray:
        """:meth:`touches` for ``N`` discs: ``p`` (N,2), ``r`` scalar or (N,) -> bool (N,)."""
        p = np.asarray(p, dtype=float).reshape(-1, 2)
        radii = np.broadcast_to(np.asarray(r, dtype=float), (len(p),))
        if self.space is None:
            return np.zeros(len(p), dtype=bool)
        return np.array([self.touches(pi, ri) for pi, ri in zip(p, radii)], dtype=bool)

    def cast_rays(self, origins: np.ndarray, directions: np.ndarray, lengths: np.ndarray) -> np.ndarray:
        """Distance to the first static surface along each ray, ``inf`` where none.

        ``origins`` (K,2) and unit ``directions`` (K,2) in world coordinates;
        each ray is cast as a zero-radius segment of its ``lengths`` (K,) entry,
        so hits beyond it are not reported. A ray starting inside a shape hits
        at distance 0 (pymunk reports alpha 0 there).
        """
        out = np.full(len(origins), np.inf)
        if self.space is None:
            return out
        query = self.space.segment_query_first
        for k, (o, d, length) in enumerate(zip(origins.tolist(), directions.tolist(), lengths.tolist())):
            if not length > 0.0:
                continue
            end = (o[0] + d[0] * length, o[1] + d[1] * length)
            hit = query((o[0], o[1]), end, 0.0, _QUERY_FILTER)
            if hit is not None:
                # alpha is the fraction of the segment before the hit.
                out[k] = hit.alpha * length
        return out
