"""Has a landed vehicle settled, or can it still tip? Pure geometry and mechanics, no MuJoCo.

A landing is judged settled when whatever motion it has left cannot tip it: it stands on at least
three footpads, the plumb line through its centre of mass passes inside their support polygon,
and its kinetic energy is a small fraction of the energy stability margin, the least work that
lifting the centre of mass over an edge of that polygon takes (Messuri and Klein, "Automatic body
regulation for maintaining stability of a legged vehicle during rough-terrain locomotion", IEEE
J. Robotics and Automation 1(3), 1985). docs/landing_verdict.md gives the whole rule.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial import ConvexHull, QhullError

UP = np.array([0.0, 0.0, 1.0])  # world up: gravity acts along -z


def support_polygon(points) -> np.ndarray | None:
    """Indices of the contact points (k, 3) on the convex hull of their horizontal projections,
    in counter-clockwise order; None when they do not span an area (fewer than three, or in line)."""
    points = np.asarray(points, float)
    if len(points) < 3:
        return None
    try:
        hull = ConvexHull(points[:, :2])
    except QhullError:  # collinear or coincident: no area to stand on
        return None
    return hull.vertices


def support_overhang(points, cg) -> float:
    """How far (m, horizontally) the plumb line through ``cg`` passes outside the support polygon
    of the contact ``points`` (k, 3, world, z up): the largest distance of its foot beyond an edge
    line, positive outside (where gravity turns the vehicle over that edge), negative inside (minus
    the distance to the nearest edge). +inf when the points span no polygon.

    Called many times per landing (landing._Judge), so in plain floats: a few microseconds for the
    footpads in leg order, which seen from above are a convex counter-clockwise ring on any vehicle
    not lying on its side; other point sets go through their convex hull."""
    xy = [(float(p[0]), float(p[1])) for p in points]
    if not _convex_ring(xy):
        order = support_polygon(np.asarray(points, float))
        if order is None:
            return math.inf
        xy = [xy[i] for i in order]
    cx, cy = float(cg[0]), float(cg[1])
    worst = -math.inf
    for i, (x0, y0) in enumerate(xy):
        x1, y1 = xy[i + 1 - len(xy)]
        ex, ey = x1 - x0, y1 - y0
        # Counter-clockwise ring: the outward normal of edge (ex, ey) is (ey, -ex) / |e|.
        worst = max(worst, (ey * (cx - x0) - ex * (cy - y0)) / math.hypot(ex, ey))
    return worst


def inside_support(points, cg) -> np.ndarray:
    """For many states at once: points (m, k, 3) and cg (m, 3). True where the points in their
    order are a convex counter-clockwise ring (:func:`_convex_ring`) and the plumb line through cg
    is on the inner side of every edge or on it, so that :func:`support_overhang` is <= 0; the
    same arithmetic, element by element. False says nothing: ask support_overhang."""
    points, cg = np.asarray(points, float), np.asarray(cg, float)
    x, y, k = points[..., 0], points[..., 1], points.shape[1]
    before, after = np.arange(-1, k - 1) % k, np.arange(1, k + 1) % k
    # corner i: points i - 2, i - 1, i as _convex_ring takes them (here i - 1, i, i + 1: the same set)
    x0, y0, x2, y2 = x[:, before], y[:, before], x[:, after], y[:, after]
    convex = np.all((x - x0) * (y2 - y) - (y - y0) * (x2 - x) > 0.0, axis=1)
    ex, ey = x2 - x, y2 - y  # edge i: point i to point i + 1, as support_overhang walks them
    return convex & np.all(ey * (cg[:, 0:1] - x) - ex * (cg[:, 1:2] - y) <= 0.0, axis=1)


def _convex_ring(xy: list[tuple[float, float]]) -> bool:
    """Are the points, in their order, the corners of a convex counter-clockwise polygon?"""
    n = len(xy)
    if n < 3:
        return False
    for i in range(n):
        (x0, y0), (x1, y1), (x2, y2) = xy[i - 2], xy[i - 1], xy[i]
        if (x1 - x0) * (y2 - y1) - (y1 - y0) * (x2 - x1) <= 0.0:
            return False
    return True


def energy_stability_margin(points, cg, weight: float) -> float:
    """Least work (J) that tips a rigid vehicle of ``weight`` (N) with its centre of mass at ``cg``
    over an edge of the support polygon of the contact ``points`` (k, 3, world, z up).

    Turning about the edge line through p with direction e, the centre of mass rises until it
    lies in the vertical plane of the edge: by |r_perp| sqrt(1 - e_z^2) - r_perp.z, with r_perp the
    part of cg - p normal to e. 0 when the plumb line through cg misses the polygon, or there is
    no polygon: the vehicle is already tipping.
    """
    points, cg = np.asarray(points, float), np.asarray(cg, float)
    # pads in leg order seen from above are a convex counter-clockwise ring, then its own hull (the
    # ring may start at another corner than qhull's: the same edges, the same least rise)
    order = np.arange(len(points)) if _convex_ring([(float(p[0]), float(p[1])) for p in points]) else support_polygon(points)
    if order is None:
        return 0.0
    ring = points[order]
    edges = np.roll(ring, -1, axis=0) - ring
    offset = cg - ring
    # Counter-clockwise ring: the centre of mass is inside if it is left of every edge.
    if np.any(edges[:, 0] * offset[:, 1] - edges[:, 1] * offset[:, 0] <= 0.0):
        return 0.0
    e = edges / np.linalg.norm(edges, axis=1, keepdims=True)
    r_perp = offset - np.sum(offset * e, axis=1, keepdims=True) * e
    rise = np.linalg.norm(r_perp, axis=1) * np.sqrt(np.clip(1.0 - e[:, 2] ** 2, 0.0, 1.0)) - r_perp[:, 2]
    return float(weight * max(rise.min(), 0.0))


def rigid_kinetic_energy(qvel, mass: float, inertia) -> np.ndarray:
    """Kinetic energy (J) of a rigid body from free-joint velocities (n, >= 6): linear velocity of
    the centre of mass in the world, angular velocity in the body's principal frame."""
    qvel = np.asarray(qvel, float)
    linear = np.sum(qvel[:, 0:3] ** 2, axis=1)
    angular = qvel[:, 3:6] ** 2 @ np.asarray(inertia, float)
    return 0.5 * (mass * linear + angular)
