"""Static stability of a placement, judged before the box is placed (so no unstable box is ever placed).

The rule: a box standing on the floor is stable. Otherwise its centre of mass, together with the loads
it carries, must lie inside the *shrunk* convex hull of its contact area, where the hull is scaled
about the contact centroid by ``SHRINK`` (a margin against tipping at the edge). Placing a box also
loads the boxes under it, so the rule is checked again down the support chain.

Loads travel down by contact area: a box passes its weight plus its load to its supporters in
proportion to the area it shares with each, applied at the centroid of that shared area. Mass is
volume (uniform density). This is the usual statically determinate approximation of a stack; its
physics check is ``tapnet_policy.physics_check``.

Two tests of "inside the hull" are used. For a candidate box (thousands per step), a quadrant test on
the contact rectangles: the point is inside if every closed quadrant around it holds contact area.
That is exact for one rectangular contact and only ever too cautious otherwise. For the supporters
below (few per step), their shrunk hulls are computed once at placement and tested exactly.

Arrays (``n`` = boxes of the instance; ``S`` supporters and ``V`` hull vertices at most) form the
:class:`SupportRecords` of one container. They are indexed by *slot*, the order in which boxes entered
the container, so a box's supporters always have lower slots than the box.
"""
from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

SHRINK = 0.8
"""Scale of the contact hull about its centroid inside which the centre of mass must lie."""
MAX_SUPPORTERS = 32
MAX_HULL = 64


@dataclass
class SupportRecords:
    """How each packed box of one container rests, for the load check down the stack.

    ``mass (n,)`` volume; ``center (n, 2)`` footprint centre; ``load (n,)`` and ``load_moment (n, 2)``
    the mass resting on the box and its first moment; ``on_floor (n,)``; ``hull (n, V, 2)`` with
    ``hull_n (n,)`` the shrunk contact hull (counter-clockwise); ``sup_id (n, S)``, ``sup_frac (n, S)``,
    ``sup_point (n, S, 2)``, ``sup_n (n,)``: supporters, the share of load passed to each, and where.
    """

    mass: np.ndarray
    center: np.ndarray
    load: np.ndarray
    load_moment: np.ndarray
    on_floor: np.ndarray
    hull: np.ndarray
    hull_n: np.ndarray
    sup_id: np.ndarray
    sup_frac: np.ndarray
    sup_point: np.ndarray
    sup_n: np.ndarray

    @classmethod
    def empty(cls, n: int) -> "SupportRecords":
        """Records for up to ``n`` boxes, none packed."""
        return cls(mass=np.zeros(n), center=np.zeros((n, 2)), load=np.zeros(n),
                   load_moment=np.zeros((n, 2)), on_floor=np.zeros(n, bool),
                   hull=np.zeros((n, MAX_HULL, 2)), hull_n=np.zeros(n, np.int64),
                   sup_id=np.zeros((n, MAX_SUPPORTERS), np.int64),
                   sup_frac=np.zeros((n, MAX_SUPPORTERS)),
                   sup_point=np.zeros((n, MAX_SUPPORTERS, 2)), sup_n=np.zeros(n, np.int64))

    def arrays(self):
        """The fields in the order the numba kernels take them."""
        return (self.mass, self.center, self.load, self.load_moment, self.on_floor, self.hull,
                self.hull_n, self.sup_id, self.sup_frac, self.sup_point, self.sup_n)


@numba.njit(cache=True)
def footprint_corner(ems, corner, sx, sy):
    """Where a box of footprint ``(sx, sy)`` goes in EMS ``[cx, cy, cz, dx, dy, dz]``: its footprint's
    min corner ``(x, y)``. Packing corner 0 aligns the deepest-bottom-left corners (the paper's rule);
    bit 0 of ``corner`` pushes the box against the EMS's far x side instead, bit 1 its far y side."""
    x = ems[0] + (ems[3] - sx if corner & 1 else 0)
    y = ems[1] + (ems[4] - sy if corner & 2 else 0)
    return x, y


@numba.njit(cache=True)
def footprint_cells(x_cell, y_cell, x0, y0, sx, sy):
    """Compressed-cell index ranges ``[i0, i1) x [j0, j1)`` covered by a footprint."""
    return x_cell[x0], x_cell[x0 + sx - 1] + 1, y_cell[y0], y_cell[y0 + sy - 1] + 1


@numba.njit(cache=True)
def resting_height(hc, i0, i1, j0, j1):
    """Height at which a box over compressed cells ``[i0, i1) x [j0, j1)`` comes to rest."""
    z = 0
    for i in range(i0, i1):
        for j in range(j0, j1):
            if hc[i, j] > z:
                z = hc[i, j]
    return z


@numba.njit(cache=True)
def contacts(xs, ys, hc, labels, x0, y0, sx, sy, i0, i1, j0, j1, z, rects, rect_label):
    """Write the contact rectangles of a box resting at height ``z``; returns how many.

    ``rects (K, 4)`` receives ``[xa, ya, xb, yb]`` in grid units, ``rect_label (K,)`` the slot below.
    """
    k = 0
    for i in range(i0, i1):
        for j in range(j0, j1):
            if hc[i, j] == z:
                rects[k, 0] = max(xs[i], x0)
                rects[k, 1] = max(ys[j], y0)
                rects[k, 2] = min(xs[i + 1], x0 + sx)
                rects[k, 3] = min(ys[j + 1], y0 + sy)
                rect_label[k] = labels[i, j]
                k += 1
    return k


@numba.njit(cache=True)
def _centroid(rects, k):
    area, mx, my = 0.0, 0.0, 0.0
    for r in range(k):
        a = (rects[r, 2] - rects[r, 0]) * (rects[r, 3] - rects[r, 1])
        area += a
        mx += a * 0.5 * (rects[r, 0] + rects[r, 2])
        my += a * 0.5 * (rects[r, 1] + rects[r, 3])
    return area, mx / area, my / area


@numba.njit(cache=True)
def _quadrants_covered(rects, k, px, py):
    """True when every closed quadrant around ``(px, py)`` meets a contact rectangle."""
    q = 0
    for r in range(k):
        right, left = rects[r, 2] >= px, rects[r, 0] <= px
        up, down = rects[r, 3] >= py, rects[r, 1] <= py
        if right and up:
            q |= 1
        if left and up:
            q |= 2
        if left and down:
            q |= 4
        if right and down:
            q |= 8
        if q == 15:
            return True
    return False


@numba.njit(cache=True)
def in_convex(hull, n, px, py):
    """Point-in-convex-polygon test for a counter-clockwise ``hull[:n]``; boundary counts as inside."""
    if n < 3:
        return False
    for v in range(n):
        ax, ay = hull[v, 0], hull[v, 1]
        bx, by = hull[(v + 1) % n, 0], hull[(v + 1) % n, 1]
        if (bx - ax) * (py - ay) - (by - ay) * (px - ax) < -1e-9:
            return False
    return True


@numba.njit(cache=True)
def _propagate(first, mass, center, load, load_moment, on_floor, hull, hull_n, sup_id, sup_frac,
               sup_point, delta, delta_moment, commit):
    """Push the extra loads in ``delta`` down the support graph.

    With ``commit`` the loads are added to the records; without, each loaded box is checked and the
    result says whether all of them still stand. Supporters always have lower slots than what they
    carry, so walking the slots from ``first`` down to 0 sees every extra load of a box before
    passing it on. A box on one supporter passes a load on where it acts (exact for a rigid box);
    a box on several splits it by contact area at each contact's centroid. ``delta`` and
    ``delta_moment`` are left zeroed.
    """
    ok = True
    for b in range(first, -1, -1):
        d = delta[b]
        if d == 0.0:
            continue
        if commit:
            load[b] += d
            load_moment[b, 0] += delta_moment[b, 0]
            load_moment[b, 1] += delta_moment[b, 1]
        elif ok and not on_floor[b]:
            w = mass[b] + load[b] + d
            px = (mass[b] * center[b, 0] + load_moment[b, 0] + delta_moment[b, 0]) / w
            py = (mass[b] * center[b, 1] + load_moment[b, 1] + delta_moment[b, 1]) / w
            ok = in_convex(hull[b], hull_n[b], px, py)
        single = sup_frac.shape[1] < 2 or sup_frac[b, 1] == 0.0
        for s in range(sup_id.shape[1]):
            f = sup_frac[b, s]
            if f == 0.0:
                break
            t = sup_id[b, s]
            delta[t] += d * f
            if single:
                delta_moment[t, 0] += delta_moment[b, 0]
                delta_moment[t, 1] += delta_moment[b, 1]
            else:
                delta_moment[t, 0] += d * f * sup_point[b, s, 0]
                delta_moment[t, 1] += d * f * sup_point[b, s, 1]
        delta[b] = 0.0
        delta_moment[b, 0] = 0.0
        delta_moment[b, 1] = 0.0
    return ok


@numba.njit(cache=True)
def check_placement(xs, ys, hc, labels, x_cell, y_cell, x0, y0, sx, sy, sz, shrink,
                    mass, center, load, load_moment, on_floor, hull, hull_n, sup_id, sup_frac,
                    sup_point, sup_n, rects, rect_label, delta, delta_moment):
    """Judge a box of extent ``(sx, sy, sz)`` dropped at ``(x0, y0)``: returns ``(stable, z_rest)``.

    ``rects``, ``rect_label``, ``delta``, ``delta_moment`` are scratch buffers (``delta`` zeroed).
    """
    i0, i1, j0, j1 = footprint_cells(x_cell, y_cell, x0, y0, sx, sy)
    z = resting_height(hc, i0, i1, j0, j1)
    if z == 0:
        return True, z
    k = contacts(xs, ys, hc, labels, x0, y0, sx, sy, i0, i1, j0, j1, z, rects, rect_label)
    area, cx, cy = _centroid(rects, k)
    px, py = x0 + 0.5 * sx, y0 + 0.5 * sy
    if not _quadrants_covered(rects, k, cx + (px - cx) / shrink, cy + (py - cy) / shrink):
        return False, z
    m = float(sx) * sy * sz
    first = 0
    for r in range(k):
        a = (rects[r, 2] - rects[r, 0]) * (rects[r, 3] - rects[r, 1])
        b = rect_label[r]
        delta[b] += m * a / area
        delta_moment[b, 0] += m * a / area * 0.5 * (rects[r, 0] + rects[r, 2])
        delta_moment[b, 1] += m * a / area * 0.5 * (rects[r, 1] + rects[r, 3])
        first = max(first, b)
    return _propagate(first, mass, center, load, load_moment, on_floor, hull, hull_n, sup_id,
                      sup_frac, sup_point, delta, delta_moment, False), z


@numba.njit(cache=True)
def placement_mask(extents, state_ok, ems, corner, height, xs, ys, hc, labels, x_cell, y_cell,
                   shrink, mass, center, load, load_moment, on_floor, hull, hull_n, sup_id, sup_frac,
                   sup_point, sup_n):
    """Validity ``(N, M)`` and resting height ``(N, M)`` of every (oriented box, EMS) pair.

    ``corner (M,)`` is each candidate's packing corner (:func:`footprint_corner`).

    It lives here, beside :func:`check_placement`, on purpose: numba's on-disk cache of a kernel is
    invalidated only by changes to the kernel's own file, so a caller cached in another module kept
    running an old copy of its callees after they changed (a mask that disagreed with ``place``).
    """
    n, m = extents.shape[0], ems.shape[0]
    valid = np.zeros((n, m), dtype=np.bool_)
    z_rest = np.zeros((n, m), dtype=np.int32)
    rects = np.empty((hc.shape[0] * hc.shape[1], 4), dtype=np.float64)
    rect_label = np.empty(hc.shape[0] * hc.shape[1], dtype=np.int64)
    delta = np.zeros(mass.shape[0])
    delta_moment = np.zeros((mass.shape[0], 2))
    for j in range(n):
        if not state_ok[j]:
            continue
        sx, sy, sz = extents[j, 0], extents[j, 1], extents[j, 2]
        for k in range(m):
            if sx > ems[k, 3] or sy > ems[k, 4]:
                continue
            x0, y0 = footprint_corner(ems[k], corner[k], sx, sy)
            i0, i1, j0, j1 = footprint_cells(x_cell, y_cell, x0, y0, sx, sy)
            z = resting_height(hc, i0, i1, j0, j1)
            if z + sz > height:
                continue
            stable, _ = check_placement(xs, ys, hc, labels, x_cell, y_cell, x0, y0, sx, sy, sz,
                                        shrink, mass, center, load, load_moment, on_floor, hull,
                                        hull_n, sup_id, sup_frac, sup_point, sup_n, rects,
                                        rect_label, delta, delta_moment)
            valid[j, k] = stable
            z_rest[j, k] = z
    return valid, z_rest


@numba.njit(cache=True)
def convex_hull(points):
    """Counter-clockwise convex hull of ``(P, 2)`` points (Andrew's monotone chain), ``(V, 2)``."""
    order = np.argsort(points[:, 0] * 1e7 + points[:, 1])  # grid coordinates: x, then y
    pts = points[order]
    hull = np.empty((2 * len(pts) + 1, 2))
    n = 0
    for sweep in range(2):
        start = n
        for q in range(len(pts)):
            p = pts[q] if sweep == 0 else pts[len(pts) - 1 - q]
            while n >= start + 2 and ((hull[n - 1, 0] - hull[n - 2, 0]) * (p[1] - hull[n - 2, 1])
                                      - (hull[n - 1, 1] - hull[n - 2, 1]) * (p[0] - hull[n - 2, 0])) <= 0:
                n -= 1
            hull[n] = p
            n += 1
        n -= 1  # the last point of each chain starts the other
    return hull[:max(n, 0)]


def record_placement(rec: SupportRecords, box: int, rects: np.ndarray, rect_label: np.ndarray,
                     x0: int, y0: int, size, z: int, shrink: float = SHRINK) -> None:
    """Enter the box placed into slot ``box`` into ``rec`` and add its weight to every box under it.

    ``rects (K, 4)`` / ``rect_label (K,)`` are its contacts as :func:`contacts` gives them.
    """
    sx, sy, sz = size
    rec.mass[box] = float(sx) * sy * sz
    rec.center[box] = (x0 + 0.5 * sx, y0 + 0.5 * sy)
    rec.on_floor[box] = z == 0
    if z == 0:
        return
    areas = (rects[:, 2] - rects[:, 0]) * (rects[:, 3] - rects[:, 1])
    mids = 0.5 * (rects[:, :2] + rects[:, 2:])
    centroid = (areas[:, None] * mids).sum(0) / areas.sum()
    corners = np.concatenate([rects[:, [0, 1]], rects[:, [2, 1]], rects[:, [2, 3]], rects[:, [0, 3]]])
    hull = convex_hull(corners)[:MAX_HULL]
    rec.hull[box, :len(hull)] = centroid + shrink * (hull - centroid)
    rec.hull_n[box] = len(hull)
    supporters = np.unique(rect_label)[:MAX_SUPPORTERS]
    delta, delta_moment = np.zeros(len(rec.mass)), np.zeros((len(rec.mass), 2))
    for s, b in enumerate(supporters):
        on_b = rect_label == b
        share = areas[on_b].sum() / areas.sum()
        rec.sup_id[box, s] = b
        rec.sup_frac[box, s] = share
        rec.sup_point[box, s] = (areas[on_b, None] * mids[on_b]).sum(0) / areas[on_b].sum()
        delta[b] += rec.mass[box] * share
        delta_moment[b] += rec.mass[box] * share * rec.sup_point[box, s]
    rec.sup_n[box] = len(supporters)
    _propagate(int(supporters.max()), *rec.arrays()[:10], delta, delta_moment, True)
