"""Convex polygons in the plane: validation, half-plane form, inside and crossing tests.

A convex polygon with counter-clockwise vertices ``v_0 .. v_{m-1}`` is stored in
half-plane form: ``p`` is in the closed polygon iff ``normals @ p <= offsets`` for
every edge, with ``normals`` the unit outward edge normals. All lengths are metres.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "ConvexPolygon",
    "polygon_problem",
    "box_problem",
    "points_in_polygon",
    "segment_polygon_entry",
    "polygon_intersects_box",
    "polygons_overlap",
    "distance_to_polygon",
]

FloatArray = NDArray[np.float64]

_REL_TOL = 1e-12


def polygon_problem(vertices: object, *, coordinate_limit: float | None = None,
                    max_vertices: int | None = None) -> str | None:
    """Say what is wrong with a polygon's vertex list, or return None if it is valid.

    Valid means: at least 3 finite (x, y) vertices, no vertex repeated, not all
    collinear, strictly convex (no three consecutive collinear vertices) and in
    counter-clockwise order. With ``coordinate_limit``, every ``|x|, |y|`` must be at most
    that [m]; with ``max_vertices``, at most that many vertices. The work is
    ``O(m log m)`` for ``m`` vertices (one pass over the turns, repeats by sorting).

    Examples
    --------
    >>> polygon_problem([[0, 0], [1, 0], [0, 1]]) is None
    True
    >>> polygon_problem([[0, 0], [0, 1], [1, 0]])
    'polygon is clockwise (vertices must be counter-clockwise)'
    >>> polygon_problem([[0, 0], [1e9, 0], [0, 1]], coordinate_limit=1e6)
    'vertex 1 exceeds the coordinate limit (|x|, |y| <= 1000000 m)'
    """
    if max_vertices is not None and isinstance(vertices, (list, tuple)) and len(vertices) > max_vertices:
        return f"too many vertices: {len(vertices)} (the limit is {max_vertices} per polygon)"
    try:
        v = np.asarray(vertices, dtype=float)
    except OverflowError:  # a Python integer beyond the float range
        if coordinate_limit is not None:
            return f"a vertex exceeds the coordinate limit (|x|, |y| <= {coordinate_limit:.0f} m)"
        return "vertices must be finite numbers (no NaN or inf)"
    except (TypeError, ValueError):
        return "must be a list of [x, y] pairs of numbers"
    if v.shape == (0,):  # an empty list: no vertices at all
        v = v.reshape(0, 2)
    if v.ndim != 2 or v.shape[1] != 2:
        return "must be a list of [x, y] pairs of numbers"
    m = v.shape[0]
    if max_vertices is not None and m > max_vertices:
        return f"too many vertices: {m} (the limit is {max_vertices} per polygon)"
    if m < 3:
        return f"a polygon needs at least 3 vertices, got {m}"
    if not np.all(np.isfinite(v)):
        return "vertices must be finite numbers (no NaN or inf)"
    if coordinate_limit is not None:
        big = np.max(np.abs(v), axis=1) > coordinate_limit
        if np.any(big):
            return f"vertex {int(np.argmax(big))} exceeds the coordinate limit (|x|, |y| <= {coordinate_limit:.0f} m)"
    repeat = _repeated_vertex(v)
    if repeat is not None:
        return f"vertex {repeat[1]} repeats vertex {repeat[0]}"
    e = np.roll(v, -1, axis=0) - v
    turn = e[:, 0] * np.roll(e, -1, axis=0)[:, 1] - e[:, 1] * np.roll(e, -1, axis=0)[:, 0]
    # Turns scale with the polygon's size, not with its distance from the origin: a turn
    # counts as straight below 1e-9 of the square of the extent or of the two edges'
    # lengths (so that many short edges are not straight), but never below rounding.
    extent = float(np.max(np.ptp(v, axis=0)))
    length = np.hypot(e[:, 0], e[:, 1])
    nxt = np.roll(length, -1)
    scale = max(float(np.max(np.abs(v))), 1.0)
    tol = np.maximum(1e-9 * np.minimum(extent * extent, length * nxt), 8e-16 * scale * (length + nxt))
    w = v - v[0]  # shoelace about a vertex: no cancellation far from the origin
    area2 = float(np.sum(w[:, 0] * np.roll(w, -1, axis=0)[:, 1] - np.roll(w, -1, axis=0)[:, 0] * w[:, 1]))
    if np.all(np.abs(turn) <= tol):
        return "vertices are all collinear"
    if np.all(turn <= tol) and area2 < 0:
        return "polygon is clockwise (vertices must be counter-clockwise)"
    if np.any(turn < -tol) or area2 <= 0:
        return "polygon is not convex"
    if np.any(np.abs(turn) <= tol):
        k = int(np.argmax(np.abs(turn) <= tol))
        return f"vertex {(k + 1) % m} is collinear with its neighbours"
    # A star polygon turns left at every vertex yet winds more than once.
    ang = np.arctan2(e[:, 1], e[:, 0])
    total = float(np.sum(np.mod(np.diff(np.append(ang, ang[0])), 2 * np.pi)))
    if total > 2 * np.pi + 1e-6:
        return "polygon is not convex (it winds around more than once)"
    return None


def _repeated_vertex(v: FloatArray) -> tuple[int, int] | None:
    """The first pair ``(i, j)``, ``i < j``, of (nearly) equal vertices, or None; ``O(m log m)``.

    Two vertices repeat when they agree to ``1e-12`` of the largest coordinate. Consecutive
    vertices (cyclically) are compared directly; any others are found as neighbours in the
    lexicographic order (a near repeat that sorting separates is not convex either and is
    reported as such by the turn tests).
    """
    m = v.shape[0]
    scale = max(float(np.max(np.abs(v))), 1.0)
    tol = _REL_TOL * scale
    pairs: list[tuple[int, int]] = []
    close = np.max(np.abs(np.roll(v, -1, axis=0) - v), axis=1) <= tol
    pairs += [tuple(sorted((int(k), int((k + 1) % m)))) for k in np.flatnonzero(close)]  # type: ignore[misc]
    order = np.lexsort((v[:, 1], v[:, 0]))
    s = v[order]
    near = np.max(np.abs(s[1:] - s[:-1]), axis=1) <= tol
    pairs += [tuple(sorted((int(order[k]), int(order[k + 1])))) for k in np.flatnonzero(near)]  # type: ignore[misc]
    return min(pairs, key=lambda p: (p[1], p[0])) if pairs else None


def box_problem(interval: object, *, limit: float | None = None, min_width: float = 0.0) -> str | None:
    """Say what is wrong with an interval ``[lo, hi]``, or return None if it is valid.

    With ``limit``, both ends must satisfy ``|end| <= limit``; ``hi - lo`` must be at
    least ``min_width`` (and positive).

    Examples
    --------
    >>> box_problem([0.0, 1.0]) is None
    True
    >>> box_problem([1.0, 1.0])
    'interval [1.0, 1.0] is empty (need lo < hi)'
    >>> box_problem([-1e308, 1e308], limit=1e6)
    'interval ends must be within +-1000000 (got [-1e+308, 1e+308])'
    """
    if not isinstance(interval, (list, tuple)) or len(interval) != 2:
        return "must be an interval [lo, hi] of two numbers"
    if not all(isinstance(a, (int, float)) and not isinstance(a, bool) for a in interval):
        return "must be an interval [lo, hi] of two numbers"
    try:
        lo, hi = float(interval[0]), float(interval[1])
    except OverflowError:  # a Python integer beyond the float range
        return "interval ends must be finite numbers" + (f" within +-{limit:.0f}" if limit is not None else "")
    if not (np.isfinite(lo) and np.isfinite(hi)):
        return "interval ends must be finite numbers (no NaN or inf)"
    if limit is not None and max(abs(lo), abs(hi)) > limit:
        return f"interval ends must be within +-{limit:.0f} (got [{lo:g}, {hi:g}])"
    if lo > hi:
        return f"interval [{lo}, {hi}] is inverted (need lo < hi)"
    if lo == hi:
        return f"interval [{lo}, {hi}] is empty (need lo < hi)"
    if hi - lo < min_width:
        return f"interval [{lo}, {hi}] is narrower than {min_width:g}"
    return None


@dataclass(frozen=True, eq=False)
class ConvexPolygon:
    """A convex polygon given by counter-clockwise vertices [m].

    Attributes
    ----------
    vertices
        ``(m, 2)`` vertices, counter-clockwise.
    normals
        ``(m, 2)`` unit outward normal of edge ``k`` (from vertex ``k`` to ``k + 1``).
    offsets
        ``(m,)`` with ``normals[k] @ p <= offsets[k]`` for points ``p`` of the polygon.

    Examples
    --------
    >>> sq = ConvexPolygon.from_vertices([[0, 0], [2, 0], [2, 2], [0, 2]])
    >>> sq.normals[0].tolist(), float(sq.offsets[0])
    ([0.0, -1.0], 0.0)
    """

    vertices: FloatArray
    normals: FloatArray
    offsets: FloatArray

    @classmethod
    def from_vertices(cls, vertices: object) -> ConvexPolygon:
        """Build from counter-clockwise vertices; raise ValueError if invalid."""
        problem = polygon_problem(vertices)
        if problem is not None:
            raise ValueError(problem)
        v = np.array(vertices, dtype=float)
        e = np.roll(v, -1, axis=0) - v
        n = np.stack([e[:, 1], -e[:, 0]], axis=1)
        n /= np.linalg.norm(n, axis=1, keepdims=True)
        c = np.einsum("ij,ij->i", n, v)
        for arr in (v, n, c):
            arr.setflags(write=False)
        return cls(vertices=v, normals=n, offsets=c)

    def translated(self, dx: float, dy: float) -> ConvexPolygon:
        """Return the polygon moved by ``(dx, dy)`` metres."""
        return ConvexPolygon.from_vertices(self.vertices + np.array([dx, dy]))

    @property
    def area(self) -> float:
        """Area [m^2] by the shoelace formula."""
        v = self.vertices
        w = np.roll(v, -1, axis=0)
        return 0.5 * float(np.sum(v[:, 0] * w[:, 1] - w[:, 0] * v[:, 1]))


def points_in_polygon(points: FloatArray, poly: ConvexPolygon, tol: float = 0.0) -> NDArray[np.bool_]:
    """Whether each of ``(n, 2)`` points lies in the closed polygon (grown by ``tol`` m).

    Examples
    --------
    >>> sq = ConvexPolygon.from_vertices([[0, 0], [1, 0], [1, 1], [0, 1]])
    >>> points_in_polygon(np.array([[0.5, 0.5], [1.0, 0.5], [2.0, 0.0]]), sq).tolist()
    [True, True, False]
    """
    p = np.asarray(points, dtype=float)
    return np.all(p @ poly.normals.T <= poly.offsets + tol, axis=-1)


def distance_to_polygon(points: FloatArray, poly: ConvexPolygon) -> FloatArray:
    """Euclidean distance [m] from each of ``(n, 2)`` points to the closed polygon (0 inside).

    Examples
    --------
    >>> sq = ConvexPolygon.from_vertices([[0, 0], [1, 0], [1, 1], [0, 1]])
    >>> distance_to_polygon(np.array([[0.5, 0.5], [4.0, 5.0]]), sq).round(6).tolist()
    [0.0, 5.0]
    """
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    a = poly.vertices
    e = np.roll(a, -1, axis=0) - a
    rel = p[:, None, :] - a[None, :, :]
    t = np.clip(np.einsum("nmk,mk->nm", rel, e) / np.einsum("mk,mk->m", e, e), 0.0, 1.0)
    closest = a[None] + t[..., None] * e[None]
    d = np.min(np.linalg.norm(p[:, None, :] - closest, axis=-1), axis=1)
    return np.where(points_in_polygon(p, poly), 0.0, d)


def segment_polygon_entry(p0: FloatArray, p1: FloatArray, poly: ConvexPolygon) -> FloatArray:
    """Fraction along each segment ``p0 -> p1`` where it first touches the closed polygon.

    Cyrus-Beck clipping, exact up to rounding: a segment that only grazes a vertex or
    runs along an edge counts as touching.

    Parameters
    ----------
    p0, p1
        ``(n, 2)`` segment ends [m].
    poly
        The polygon.

    Returns
    -------
    ndarray
        ``(n,)`` fraction in ``[0, 1]``, or ``inf`` where the segment misses the polygon.

    Examples
    --------
    >>> sq = ConvexPolygon.from_vertices([[0, 0], [1, 0], [1, 1], [0, 1]])
    >>> segment_polygon_entry(np.array([[-1.0, 0.5]]), np.array([[1.0, 0.5]]), sq).tolist()
    [0.5]
    """
    p0 = np.asarray(p0, dtype=float).reshape(-1, 2)
    d = np.asarray(p1, dtype=float).reshape(-1, 2) - p0
    num = poly.offsets[None, :] - p0 @ poly.normals.T  # (n, m): >= 0 inside edge k
    den = d @ poly.normals.T
    with np.errstate(divide="ignore", invalid="ignore"):
        t = num / den
    lower = np.where(den < 0, t, -np.inf)
    upper = np.where(den > 0, t, np.inf)
    t_in = np.maximum(np.max(lower, axis=1), 0.0)
    t_out = np.minimum(np.min(upper, axis=1), 1.0)
    parallel_out = np.any((den == 0) & (num < 0), axis=1)
    hit = (t_in <= t_out) & ~parallel_out
    return np.where(hit, t_in, np.inf)


def polygon_intersects_box(poly: ConvexPolygon, x: tuple[float, float], y: tuple[float, float]) -> bool:
    """Whether the closed polygon and the closed axis-aligned rectangle ``x`` by ``y`` meet.

    Separating-axis test over the rectangle's axes and the polygon's edge normals.

    Examples
    --------
    >>> sq = ConvexPolygon.from_vertices([[0, 0], [1, 0], [1, 1], [0, 1]])
    >>> polygon_intersects_box(sq, (1.0, 2.0), (0.0, 1.0)), polygon_intersects_box(sq, (1.1, 2.0), (0.0, 1.0))
    (True, False)
    """
    rect = ConvexPolygon.from_vertices([[x[0], y[0]], [x[1], y[0]], [x[1], y[1]], [x[0], y[1]]])
    return polygons_overlap(poly, rect, gap=0.0)


def polygons_overlap(a: ConvexPolygon, b: ConvexPolygon, gap: float = 0.0) -> bool:
    """Whether two closed convex polygons fail a separating-axis test with clearance ``gap`` [m].

    Returns False only when some edge normal of either polygon separates them by more
    than ``gap``; so True whenever they touch or are closer than ``gap`` (conservative:
    polygons a little more than ``gap`` apart across a corner may also give True).

    Examples
    --------
    >>> s1 = ConvexPolygon.from_vertices([[0, 0], [1, 0], [1, 1], [0, 1]])
    >>> polygons_overlap(s1, s1.translated(1.5, 0.0)), polygons_overlap(s1, s1.translated(1.5, 0.0), gap=1.0)
    (False, True)
    """
    for poly, other in ((a, b), (b, a)):
        proj_other = other.vertices @ poly.normals.T  # (m_other, m_poly)
        if np.any(np.min(proj_other, axis=0) > poly.offsets + gap):
            return False
    return True
