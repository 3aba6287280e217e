"""Vectorised 2-D ray casting against segments and discs, for the lidar and for satellite lines
of sight.

A scan's beams are equally spaced in angle. Instead of testing every beam against every
object (811 × n), each object is first turned into the range of beam indices it can cover
(the angle it subtends as seen from the sensor), and only those (beam, object) pairs are
intersected — a few thousand per scan in a city block. The nearest hit per beam is a
``np.minimum.at`` reduction.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

__all__ = ["cast_fan", "cast_rays", "ray_segment_distances"]

_TWO_PI = 2.0 * math.pi


def _pairs(first: NDArray[np.int64], last: NDArray[np.int64]) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """(object index, beam index) for every beam in [first, last] of every object."""
    counts = np.maximum(last - first + 1, 0)
    total = int(counts.sum())
    if total == 0:
        empty = np.empty(0, dtype=np.int64)
        return empty, empty
    obj = np.repeat(np.arange(len(first)), counts)
    starts = np.repeat(np.cumsum(counts) - counts, counts)
    beam = np.repeat(first, counts) + (np.arange(total) - starts)
    return obj, beam


def _beam_ranges(
    centre: NDArray[np.float64], half: NDArray[np.float64], start: float, step: float, count: int
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Beam index ranges covering angles centre ± half (angles relative to the first beam).

    An interval may wrap past 2π (objects behind the sensor); it is split into two pieces.
    """
    lo = np.mod(centre - half - start, _TWO_PI)
    hi = lo + 2.0 * half
    first = np.ceil(lo / step - 1e-9).astype(np.int64)
    last = np.floor(hi / step + 1e-9).astype(np.int64)
    # The part wrapping past 2π starts again at beam 0.
    wrap = hi >= _TWO_PI
    first2 = np.zeros(int(wrap.sum()), dtype=np.int64)
    last2 = np.floor((hi[wrap] - _TWO_PI) / step + 1e-9).astype(np.int64)
    first = np.concatenate([first, first2])
    last = np.minimum(np.concatenate([last, last2]), count - 1)
    return first, last


def cast_fan(
    origin: tuple[float, float],
    start: float,
    step: float,
    count: int,
    *,
    segments: NDArray[np.float64] | None = None,
    discs: NDArray[np.float64] | None = None,
    max_range: float = math.inf,
) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """Distances along ``count`` beams at angles ``start + i·step`` (radians, ENU: 0 = east, CCW).

    Parameters
    ----------
    origin
        The sensor position (x, y) in metres.
    start, step, count
        The fan of beams; ``step > 0``, ``count·step ≤ 2π``.
    segments
        ``(n, 4)`` x1, y1, x2, y2.
    discs
        ``(m, 3)`` x, y, radius.
    max_range
        Hits farther away are ignored.

    Returns
    -------
    (ranges, hit)
        ``ranges[i]`` is the distance to the nearest hit of beam i (``inf`` for none); ``hit[i]``
        the index of the object hit: segments 0…n−1, discs n…n+m−1, −1 for none.
    """
    if step <= 0 or count <= 0 or count * step > _TWO_PI + 1e-9:
        raise ValueError(f"fan: need step > 0 and count·step ≤ 2π, got step={step}, count={count}")
    ox, oy = origin
    ranges = np.full(count, np.inf)
    pair_t: list[NDArray[np.float64]] = []
    pair_beam: list[NDArray[np.int64]] = []
    pair_obj: list[NDArray[np.int64]] = []
    n_seg = 0
    if segments is not None and len(segments):
        n_seg = len(segments)
        ax, ay = segments[:, 0] - ox, segments[:, 1] - oy
        bx, by = segments[:, 2] - ox, segments[:, 3] - oy
        ta, tb = np.arctan2(ay, ax), np.arctan2(by, bx)
        delta = np.mod(tb - ta + math.pi, _TWO_PI) - math.pi
        centre = ta + delta / 2.0
        half = np.abs(delta) / 2.0
        first, last = _beam_ranges(centre, half, start, step, count)
        # _beam_ranges appended the wrapped pieces after the originals: map them back.
        wrapped = np.nonzero(np.mod(centre - half - start, _TWO_PI) + 2.0 * half >= _TWO_PI)[0]
        owner = np.concatenate([np.arange(n_seg), wrapped])
        obj, beam = _pairs(first, last)
        if len(obj):
            k = owner[obj]
            phi = start + beam * step
            dx, dy = np.cos(phi), np.sin(phi)
            ex, ey = bx[k] - ax[k], by[k] - ay[k]
            denom = dx * ey - dy * ex
            ok = np.abs(denom) > 1e-12
            safe = np.where(ok, denom, 1.0)
            t = (ax[k] * ey - ay[k] * ex) / safe
            s = (ax[k] * dy - ay[k] * dx) / safe
            ok &= (t > 0) & (s >= -1e-9) & (s <= 1 + 1e-9)
            pair_t.append(t[ok])
            pair_beam.append(beam[ok])
            pair_obj.append(k[ok])
    if discs is not None and len(discs):
        cx, cy, r = discs[:, 0] - ox, discs[:, 1] - oy, discs[:, 2]
        dist = np.hypot(cx, cy)
        outside = dist > r
        centre = np.arctan2(cy, cx)
        half = np.where(outside, np.arcsin(np.clip(r / np.where(dist > 0, dist, 1.0), 0, 1)), math.pi)
        first, last = _beam_ranges(centre, half, start, step, count)
        wrapped = np.nonzero(np.mod(centre - half - start, _TWO_PI) + 2.0 * half >= _TWO_PI)[0]
        owner = np.concatenate([np.arange(len(discs)), wrapped])
        obj, beam = _pairs(first, last)
        if len(obj):
            k = owner[obj]
            phi = start + beam * step
            dx, dy = np.cos(phi), np.sin(phi)
            proj = cx[k] * dx + cy[k] * dy
            perp2 = dist[k] ** 2 - proj**2
            disc2 = r[k] ** 2 - perp2
            ok = disc2 >= 0
            root = np.sqrt(np.where(ok, disc2, 0.0))
            # From outside: the near intersection; from inside (a pedestrian on the sensor): the far one.
            t = np.where(outside[k], proj - root, proj + root)
            ok &= t > 0
            pair_t.append(t[ok])
            pair_beam.append(beam[ok])
            pair_obj.append(k[ok] + n_seg)
    hit = np.full(count, -1, dtype=np.int64)
    if pair_t:
        t = np.concatenate(pair_t)
        beam = np.concatenate(pair_beam)
        objects = np.concatenate(pair_obj)
        near = t <= max_range
        t, beam, objects = t[near], beam[near], objects[near]
        if len(t):
            np.minimum.at(ranges, beam, t)
            # The object of each beam's nearest hit (ties: any of them).
            best = t <= ranges[beam]
            hit[beam[best]] = objects[best]
    return ranges, hit


def ray_segment_distances(
    origin: tuple[float, float],
    angles: NDArray[np.float64],
    segments: NDArray[np.float64],
    *,
    max_range: float = math.inf,
) -> NDArray[np.float64]:
    """``(rays, segments)`` distances from ``origin`` along each ray to each segment (``inf``
    where the ray misses it). Meant for a handful of rays (satellite lines of sight)."""
    angles = np.asarray(angles, dtype=float)
    if not len(segments) or not len(angles):
        return np.full((len(angles), len(segments)), np.inf)
    ox, oy = origin
    ax, ay = segments[:, 0] - ox, segments[:, 1] - oy
    ex, ey = segments[:, 2] - segments[:, 0], segments[:, 3] - segments[:, 1]
    dx, dy = np.cos(angles)[:, None], np.sin(angles)[:, None]
    denom = dx * ey - dy * ex
    ok = np.abs(denom) > 1e-12
    safe = np.where(ok, denom, 1.0)
    t = (ax * ey - ay * ex) / safe
    s = (ax * dy - ay * dx) / safe
    ok &= (t > 0) & (s >= 0) & (s <= 1) & (t <= max_range)
    return np.where(ok, t, np.inf)


def cast_rays(
    origin: tuple[float, float],
    angles: NDArray[np.float64],
    *,
    segments: NDArray[np.float64] | None = None,
    max_range: float = math.inf,
) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """Distances along a few rays at arbitrary angles (radians, ENU) to the nearest segment.

    Returns ``(ranges, hit)`` as :func:`cast_fan` (``inf`` / −1 where nothing is hit); cost is
    rays × segments.
    """
    angles = np.asarray(angles, dtype=float)
    if segments is None or not len(segments) or not len(angles):
        return np.full(len(angles), np.inf), np.full(len(angles), -1, dtype=np.int64)
    t = ray_segment_distances(origin, angles, segments, max_range=max_range)
    hit_idx = np.argmin(t, axis=1)
    ranges = t[np.arange(len(angles)), hit_idx]
    return ranges, np.where(np.isfinite(ranges), hit_idx, -1)
