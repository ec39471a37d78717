"""Excavators: tracked, wheeled, backhoe loader.

Frame: +y up, +x forward, z lateral; the left–right mirror plane is z = 0. A tracked or wheeled
excavator digs ahead of itself (boom, stick and bucket towards +x, operator cab on the −z side
of the upper body); a backhoe loader carries its loader bucket at the front (+x) and its digging
arm (boom, stick, bucket) and stabilisers at the rear (−x).

Labels: track, wheel, chassis, cab, counterweight, boom, stick, bucket, arm, blade.

The running gear is one part per side, mirrored across z = 0 — the machines' left–right mirror
pair: a track, or the side's row of tyres.

* tracked: two mirrored crawler tracks (each a grousered belt loop around a track frame, with
  half of the car body and, sometimes, a row of road wheels on its outer face), the upper body
  (``cab``: turntable, deck, engine cover, operator cabin), optionally a separate counterweight
  and a dozer blade, then boom, stick and bucket. 6–8 parts.
* wheeled: the chassis (undercarriage frame and axles with the upper body on its turntable),
  a wheel part on each side (2 or 3 tyres, mirrored), optional counterweight and rear blade,
  boom, stick, bucket. 6–8 parts.
* backhoe: the chassis (hood, body, loader tower, the stabiliser legs, and a glazed cab or an
  open canopy), a wheel part on each side (big rear and small front tyre, mirrored), a loader
  bucket on its lift frame (two lift arms joined by a cross tube, label arm), a rear boom, stick
  and bucket. 8 parts.

About 7 parts on average (tracked 6.5, wheeled 6.5, backhoe 8). Meshes are built here directly
as lofts of cross-sections (closed, outward wound, cheap); a shape takes a few milliseconds.
"""
from __future__ import annotations

import numpy as np
from scipy.spatial import ConvexHull

from . import primitives as P
from . import register
from .base import ShapeBuilder
from .meshkit import cross as _cross, join as _join, part as _part

X, Y, Z = np.eye(3)
LABELS = ("track", "wheel", "chassis", "cab", "counterweight", "boom", "stick", "bucket", "arm", "blade")


# --- fast closed meshes -------------------------------------------------------------------------
# Pieces are (vertices, faces) pairs, outward wound; a part's mesh is made once from its pieces.
_TOPO: dict = {}



def _topo(s_n, m, closed):
    key = (s_n, m, closed)
    f = _TOPO.get(key)
    if f is None:
        k = np.arange(m)
        k1 = np.roll(k, -1)
        s = np.arange(s_n if closed else s_n - 1)[:, None]
        s1 = (s + 1) % s_n
        a, b, c, d = s * m + k, s * m + k1, s1 * m + k, s1 * m + k1
        f = [np.stack([a, b, d], -1).reshape(-1, 3), np.stack([a, d, c], -1).reshape(-1, 3)]
        if not closed:
            i0, e = s_n * m, (s_n - 1) * m
            f += [np.stack([np.full(m, i0), k1, k], -1), np.stack([np.full(m, i0 + 1), e + k, e + k1], -1)]
        f = _TOPO[key] = np.concatenate(f)
    return f


def _loft(rings, closed=False, caps=None):
    """Closed piece through rings (S, M, 3) of corresponding points — or one piece made of a batch
    (B, S, M, 3) of alike rings; open ends are capped with a fan about the ring centroid (or
    ``caps``), or joined when ``closed``."""
    r = np.asarray(rings, float)
    batch = r.ndim == 4
    if not batch:
        r = r[None]
    n_b, s_n, m = r.shape[:3]
    v = r.reshape(n_b, s_n * m, 3)
    if not closed:
        ends = np.stack([r[:, 0].sum(1), r[:, -1].sum(1)], 1) / m if caps is None else np.asarray(caps, float)[None]
        v = np.concatenate([v, ends], 1)
    f = _topo(s_n, m, closed)
    t = v[0][f]
    if np.einsum("ij,ij->", t[:, 0], _cross(t[:, 1], t[:, 2])) < 0:
        f = f[:, ::-1]
    if batch:
        f = (f[None] + (np.arange(n_b) * v.shape[1])[:, None, None]).reshape(-1, 3)
    return v.reshape(-1, 3), f




def _moved(piece, rotation=None, translation=(0.0, 0.0, 0.0)):
    v, f = piece
    if rotation is not None:
        v = v @ np.asarray(rotation).T
    return v + np.asarray(translation, float), f


def _mirror_z(piece):
    """The mirror image of a piece across z = 0 (faces re-wound outward)."""
    v, f = piece
    return v * [1.0, 1.0, -1.0], f[:, ::-1]


def _frames(path, normal):
    t = np.empty_like(path)
    t[1:-1] = path[2:] - path[:-2]
    t[0], t[-1] = path[1] - path[0], path[-1] - path[-2]
    t /= np.sqrt((t * t).sum(1))[:, None]
    n = np.asarray(normal, float)
    w = n - (t @ n)[:, None] * t
    w /= np.sqrt((w * w).sum(1))[:, None]
    return w, _cross(t, w)


_SQ = np.array([(-1, -1), (1, -1), (1, 1), (-1, 1)], float)


def _bar(path, width, thick, normal=Z):
    """Rectangular bar along a polyline; width (along ``normal``) and thickness per point or
    scalar — tapered, bent booms, sticks, plates."""
    path = np.asarray(path, float)
    w, u = _frames(path, normal)
    hw = np.broadcast_to(np.asarray(width, float), (len(path),))[:, None, None] / 2
    ht = np.broadcast_to(np.asarray(thick, float), (len(path),))[:, None, None] / 2
    rings = path[:, None] + _SQ[None, :, :1] * hw * w[:, None] + _SQ[None, :, 1:] * ht * u[:, None]
    return _loft(rings)


_CS = {n: np.stack([np.cos(2 * np.pi * np.arange(n) / n), np.sin(2 * np.pi * np.arange(n) / n)], 1) for n in (8, 10, 12, 16)}


def _cyl(p0, p1, r, n=12):
    p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
    d = p1 - p0
    d = d / np.sqrt(d @ d)
    ref = np.eye(3)[int(np.argmin(np.abs(d)))]
    w = ref - (ref @ d) * d
    w = w / np.sqrt(w @ w)
    u = np.array([d[1] * w[2] - d[2] * w[1], d[2] * w[0] - d[0] * w[2], d[0] * w[1] - d[1] * w[0]])
    cs = _CS[n]
    ring = r * (cs[:, :1] * w + cs[:, 1:] * u)
    return _loft(np.stack([p0 + ring, p1 + ring]))


def _box(lo, hi):
    (x0, y0, z0), (x1, y1, z1) = lo, hi
    return _loft([[[x, y0, z0], [x, y1, z0], [x, y1, z1], [x, y0, z1]] for x in (x0, x1)])


def _prism_y(poly_xz, y0, y1):
    """A convex footprint (N, 2) in (x, z) extruded from y0 to y1."""
    p = np.asarray(poly_xz, float)
    return _loft([np.stack([p[:, 0], np.full(len(p), y), p[:, 1]], 1) for y in (y0, y1)])


def _prism_z(poly_xy, z0, z1):
    """A convex profile (N, 2) in (x, y) extruded from z0 to z1."""
    p = np.asarray(poly_xy, float)
    return _loft([np.stack([p[:, 0], p[:, 1], np.full(len(p), z)], 1) for z in (z0, z1)])


def _tyre(radius, tread, half_width, n_major=20, n_minor=8):
    """A tyre in the xy-plane (axle along z) at the origin: a torus of elliptic section (outer
    radius ``radius``, radial half-thickness ``tread``) with a rim disc and a hub."""
    rc = radius - tread
    th = 2 * np.pi * np.arange(n_major) / n_major
    ph = 2 * np.pi * np.arange(n_minor) / n_minor
    e = np.stack([np.cos(th), np.sin(th), np.zeros_like(th)], 1)[:, None, :]
    rings = (rc + tread * np.cos(ph))[None, :, None] * e + (half_width * np.sin(ph))[None, :, None] * Z
    rim = _cyl([0, 0, -0.55 * half_width], [0, 0, 0.55 * half_width], rc + 0.25 * tread, 16)
    hub = _cyl([0, 0, -0.8 * half_width], [0, 0, 0.8 * half_width], 0.35 * rc, 10)
    return _join([_loft(rings, closed=True), rim, hub])


def _bezier(p0, p1, p2, n):
    t = np.linspace(0.0, 1.0, n)[:, None]
    return (1 - t) ** 2 * p0 + 2 * t * (1 - t) * p1 + t ** 2 * p2


def _xy(u, y, s, x0=0.0, z=0.0):
    """Points in an arm's plane: ``u`` outward (x = x0 + s·u), ``y`` up."""
    u, y = np.broadcast_arrays(np.asarray(u, float), np.asarray(y, float))
    return np.stack([x0 + s * u, y, np.full(u.shape, z)], -1)


def _gap(v, lo, hi) -> float:
    """Distance between the bounds of points v and the box [lo, hi] (a lower bound of the true
    surface distance)."""
    d = np.maximum(0.0, np.maximum(np.asarray(lo) - v.max(0), v.min(0) - np.asarray(hi)))
    return float(np.linalg.norm(d))


def _bounds(piece):
    return piece[0].min(0), piece[0].max(0)


# --- parts shared by the sub-classes -----------------------------------------------------------
def _bucket(rng, h, width, teeth: bool):
    """Digging bucket in its own frame: hinge pin at the origin, hanging along −y, mouth (and the
    teeth) towards −x. A curved back plate (sweep), two side plates, a hinge boss, teeth."""
    rx, ry = h * rng.uniform(0.42, 0.5), h * rng.uniform(0.48, 0.55)
    cx, cy = -0.1 * h, -ry
    th = np.radians(np.linspace(100.0, -90.0, 9))
    arc = np.stack([cx + rx * np.cos(th), cy + ry * np.sin(th)], 1)
    lip = arc[-1] + np.array([-rng.uniform(0.45, 0.6) * h, rng.uniform(0.08, 0.16) * h])
    prof = np.vstack([arc, [0.5 * (arc[-1] + lip)], [lip]])
    t_plate = 0.07 * h
    back = _bar(np.column_stack([prof, np.zeros(len(prof))]), width, t_plate, normal=Z)
    side_poly = np.vstack([arc, [lip]])
    ts = 0.06 * h
    sides = [_prism_z(side_poly, z0, z0 + ts) for z0 in (-width / 2, width / 2 - ts)]
    boss = _cyl([0, 0, -0.35 * width], [0, 0, 0.35 * width], 0.12 * h, 10)
    pieces = [back, *sides, boss]
    if teeth:
        d = lip - prof[-2]
        d /= np.linalg.norm(d)
        nrm = np.array([-d[1], d[0]])
        n_t = int(rng.integers(4, 6))
        tw = 0.55 * width / n_t
        lt = rng.uniform(0.16, 0.22) * h
        zs = np.linspace(-width / 2 + 0.7 * tw, width / 2 - 0.7 * tw, n_t)
        rings = []
        for along, sw, st in ((-0.05 * h, tw, 1.3 * t_plate), (lt * 0.5, 0.8 * tw, t_plate), (lt, 0.35 * tw, 0.3 * t_plate)):
            c = lip + along * d
            rings.append([[*(c + a * st / 2 * nrm), e * sw / 2] for a, e in _SQ])
        rings = np.asarray(rings)
        pieces.append(_loft(rings[None] + np.stack([np.zeros_like(zs), np.zeros_like(zs), zs], 1)[:, None, None, :]))
    return _join(pieces)


def _dig_arm(b: ShapeBuilder, rng, foot, s, dims, body, keep_out, y_floor, gap):
    """Boom, stick and bucket in the plane z = 0 from ``foot`` (x, y), digging towards s·x.

    ``dims``: boom lengths l1, l2, raise angle a1 and bend (degrees), stick length ls and angle
    range a3, sections, bucket size. The stick is swung outwards until the stick and bucket stay
    ``gap`` clear of the ``keep_out`` boxes and the bucket is above ``y_floor``."""
    l1, l2, a1, bend = dims["l1"], dims["l2"], np.radians(dims["a1"]), np.radians(dims["bend"])
    f = np.asarray(foot, float)
    e = np.array([l1 * np.cos(a1), l1 * np.sin(a1)])
    a2 = a1 - bend
    t = e + l2 * np.array([np.cos(a2), np.sin(a2)])
    ctrl = e + rng.uniform(0.6, 1.0) * (e - 0.5 * t)
    path = _bezier(np.zeros(2), ctrl, t, 9)
    d0 = (path[1] - path[0]) / np.linalg.norm(path[1] - path[0])
    path = np.vstack([path[:1] - 0.12 * l1 * d0, path])
    thick = dims["boom_t"] * (0.55 + 0.45 * np.sin(np.pi * np.linspace(0, 1, len(path))) ** 0.7)
    boom = b.add(_part(_bar(_xy(path[:, 0], f[1] + path[:, 1], s, f[0]), dims["boom_w"], thick)), "boom", touches=[body])
    ls, ws, ts = dims["ls"], dims["stick_w"], dims["stick_t"]
    bv, bf = _bucket(rng, dims["bucket_h"], dims["bucket_w"], dims["teeth"])
    curl = np.radians(rng.uniform(-35.0, 30.0))
    a3 = np.radians(rng.uniform(*dims["a3"]))
    bow = rng.uniform(-0.04, 0.04) * ls
    tip = np.array([t[0], f[1] + t[1]])
    flip = P.rot(Y, np.pi) if s < 0 else np.eye(3)  # dig towards −x: turn the (z-symmetric) bucket about y
    ls_min = 0.7 * ls
    for _ in range(24):
        d = np.array([np.cos(a3), np.sin(a3)])
        nrm = np.array([-d[1], d[0]])
        sp = np.stack([tip - 0.2 * ls * d, tip + 0.4 * ls * d + bow * nrm, tip + ls * d])
        stick_path = _xy(sp[:, 0], sp[:, 1], s, f[0])
        r_s = 0.5 * np.hypot(ws, ts)
        stick_box = np.concatenate([stick_path - r_s, stick_path + r_s])  # bounds of the stick
        bucket_v = bv @ (flip @ P.rot(Z, a3 + np.pi / 2 + curl)).T + stick_path[-1]
        low = bucket_v[:, 1].min() < y_floor
        if not low and all(_gap(v, lo, hi) >= gap for v in (stick_box, bucket_v) for lo, hi in keep_out):
            break
        if low and ls > ls_min:
            ls *= 0.94  # a shorter stick first, then swing it out
        else:
            a3 += np.radians(6.0)
    else:  # pragma: no cover - the ranges are chosen so that a clear pose exists
        raise RuntimeError("excavator arm: no clear pose")
    stick = b.add(_part(_bar(stick_path, ws, np.array([1.0, 0.85, 0.65]) * ts)), "stick", touches=[boom])
    bucket = b.add(_part((bucket_v, bf)), "bucket", touches=[stick])
    return boom, stick, bucket


def _upper(b: ShapeBuilder, rng, touches, y_base, y_bottom, length, width, scale, cw_prob, rt_max,
           below=(), label="cab"):
    """The upper body (label ``label``): a turntable (radius ≤ rt_max) from y_base up to the deck
    at y_bottom, the deck and engine cover, the operator cabin on the −z front corner, in one part
    with the pieces ``below`` (a wheeled machine's undercarriage); optionally a separate
    counterweight at the rear. Slewing centre at x = 0. Returns (body, cw or None, info)."""
    xf = rng.uniform(0.33, 0.45) * length
    xr = xf - length
    hh = rng.uniform(0.6, 0.8) * scale
    w2 = width / 2
    c = 0.08 * width
    separate_cw = rng.random() < cw_prob
    if separate_cw:
        foot = [(xf, -w2 + c), (xf, w2 - c), (xf - c, w2), (xr, w2), (xr, -w2), (xf - c, -w2)]
    else:
        rr = rng.uniform(0.3, 0.45) * width
        phi = np.radians(np.linspace(90, -90, 9))
        foot = [(xf, -w2 + c), (xf, w2 - c), (xf - c, w2)] + \
               [(xr + rr - rr * np.cos(p), w2 * np.sin(p)) for p in phi] + [(xf - c, -w2)]
    deck = _prism_y(foot, y_bottom, y_bottom + hh)
    rt = min(rng.uniform(0.3, 0.38) * width, rt_max)
    turntable = _cyl([0, y_base - 0.05 * scale, 0], [0, y_bottom + 0.05 * scale, 0], rt, 16)
    # operator cabin: front corner on the −z side, slanted windscreen, a roof
    lc = rng.uniform(0.3, 0.36) * length
    wc = rng.uniform(0.36, 0.42) * width
    hc = rng.uniform(1.7, 2.0) * scale
    z0, z1 = -w2 + 0.03 * width, -w2 + 0.03 * width + wc
    x0, x1 = xf - lc, xf - 0.02 * length
    slant = rng.uniform(0.05, 0.12) * length
    y0, y1 = y_bottom + 0.1 * scale, y_bottom + hc
    cabin = _loft([[[x0, y, z0], [x1 - sl, y, z0], [x1 - sl, y, z1], [x0, y, z1]]
                   for y, sl in ((y0, 0.0), (y0 + 0.55 * (y1 - y0), 0.0), (y1, slant))])
    roof = _box([x0 - 0.02 * length, y1 - 0.04 * scale, z0 - 0.02 * width],
                [x1 - slant + 0.03 * length, y1 + 0.05 * scale, z1 + 0.02 * width])
    # engine cover with an exhaust stack on the +z rear
    ex0, ex1 = xr + 0.12 * length, xr + rng.uniform(0.4, 0.5) * length
    eh = rng.uniform(0.18, 0.3) * scale
    engine = _box([ex0, y_bottom + hh - 0.05 * scale, 0.05 * width], [ex1, y_bottom + hh + eh, w2 - 0.06 * width])
    ez = rng.uniform(0.25, 0.4) * width
    xe = ex1 - 0.08 * length
    stack = _cyl([xe, y_bottom + hh, ez], [xe, y_bottom + hh + eh + 0.35 * scale, ez], 0.05 * scale, 8)
    cab = b.add(_part(*below, deck, turntable, cabin, roof, engine, stack), label, touches=touches)
    cw = None
    if separate_cw:
        dcw = rng.uniform(0.3, 0.45) * scale
        phi = np.radians(np.linspace(90, -90, 11))
        poly = [(xr + 0.2 * scale - (dcw + 0.2 * scale) * np.cos(p), (w2 - 0.01 * width) * np.sin(p)) for p in phi]
        cw = b.add(_part(_prism_y(poly, y_bottom - 0.08 * scale, y_bottom + hh * rng.uniform(0.95, 1.15))),
                   "counterweight", touches=[cab])
    info = dict(xf=xf, xr=xr, foot=(xf - 0.05 * length, y_bottom + 0.45 * hh),
                lo=np.array([xr - 0.7 * scale, y_bottom - 0.1 * scale, -w2]), hi=np.array([xf, y_bottom + hc + 0.1 * scale, w2]))
    return cab, cw, info


def _blade(x_face, s, half_w, y0, height, thick, arm_z, arm_to_x, arm_y):
    """A dozer blade facing s·x (front face about x = x_face) with two push arms back to
    x = arm_to_x at |z| = arm_z, height arm_y; symmetric about z = 0."""
    ys = np.linspace(y0, y0 + height, 6)
    cup = 0.15 * height
    xs = x_face + s * (thick / 2 + cup - cup * ((ys - ys.mean()) / (height / 2)) ** 2)
    plate = _bar(np.stack([xs, ys, np.zeros_like(ys)], 1), 2 * half_w, thick, normal=Z)
    ya = y0 + 0.4 * height
    aw, at = 0.5 * thick + 0.1 * height, 0.6 * thick + 0.12 * height
    arms = [_bar([[x_face + s * (thick + cup), ya, sz * arm_z], [arm_to_x, arm_y, sz * arm_z]], aw, at, normal=Z)
            for sz in (-1, 1)]
    return _join([plate, *arms])


# --- tracked -------------------------------------------------------------------------------------
def _track(rng, lt, ht, wt, zt, tb, cb):
    """One crawler at z = zt: a grousered belt loop around a track frame, sprocket and idler
    hubs, and its half of the car body (|x| ≤ cb) reaching just past z = 0. Returns the piece,
    the bottom run (x_a, x_b) and the height of the belt's top."""
    rr = ht / 2
    rf = rr * rng.uniform(0.8, 0.95)
    er, ef = rng.uniform(0.05, 0.18) * ht, rng.uniform(0.0, 0.12) * ht
    cr = np.array([-lt / 2 + rr, rr + er])
    cf = np.array([lt / 2 - rf, rf + ef])
    ang = 2 * np.pi * np.arange(20) / 20
    circ = np.stack([np.cos(ang), np.sin(ang)], 1)
    xa, xb = cr[0] + 0.35 * rr, cf[0] - 0.35 * rf
    pts = np.vstack([cr + rr * circ, cf + rf * circ, [[xa, 0.0], [xb, 0.0]]])
    hull2 = pts[ConvexHull(pts).vertices]
    closed = np.vstack([hull2, hull2[:1]])
    arc = np.concatenate([[0], np.cumsum(np.linalg.norm(np.diff(closed, axis=0), axis=1))])
    n = 2 * (int(np.clip(round(arc[-1] / (1.1 * tb)), 30, 44)) // 2)
    at = np.linspace(0, arc[-1], n, endpoint=False)
    q = np.stack([np.interp(at, arc, closed[:, 0]), np.interp(at, arc, closed[:, 1])], 1)
    tan = np.roll(q, -1, 0) - np.roll(q, 1, 0)
    nrm = np.stack([tan[:, 1], -tan[:, 0]], 1)
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    o = q + np.where(np.arange(n) % 2 == 0, tb, 0.6 * tb)[:, None] * nrm  # grousers
    z0, z1 = zt - wt / 2, zt + wt / 2
    zz0, zz1 = np.full((n, 1), z0), np.full((n, 1), z1)
    rings = np.stack([np.hstack([q, zz0]), np.hstack([o, zz0]), np.hstack([o, zz1]), np.hstack([q, zz1])], 1)
    belt = _loft(rings, closed=True)
    frame = _prism_z(q + 0.3 * tb * nrm, zt - 0.35 * wt, zt + 0.35 * wt)
    hubs = [_cyl([*cr, zt], [*cr, zt + 0.42 * wt], 0.55 * rr, 12), _cyl([*cf, zt], [*cf, zt + 0.42 * wt], 0.5 * rf, 12)]
    body = _box([-cb, 0.3 * ht, -0.04 * zt], [cb, 0.8 * ht, zt])
    return _join([belt, frame, *hubs, body]), (xa, xb), float(o[:, 1].max())


def _arm_dims(rng, sc, length):
    lb = rng.uniform(0.95, 1.15) * length
    return dict(l1=0.55 * lb, l2=0.45 * lb, a1=rng.uniform(35, 58), bend=rng.uniform(60, 90),
                a3=(-rng.uniform(100, 118), -65.0), ls=rng.uniform(0.45, 0.55) * lb,
                boom_w=rng.uniform(0.4, 0.5) * sc, boom_t=rng.uniform(0.6, 0.75) * sc,
                stick_w=rng.uniform(0.3, 0.38) * sc, stick_t=rng.uniform(0.42, 0.5) * sc,
                bucket_h=rng.uniform(1.0, 1.25) * sc, bucket_w=rng.uniform(0.9, 1.2) * sc, teeth=bool(rng.random() < 0.8))


@register("excavator", "tracked")
def tracked(rng) -> ShapeBuilder:
    b = ShapeBuilder("excavator", "tracked")
    lt = rng.uniform(3.6, 4.6)
    sc = lt / 4.2  # size scale (1 for a 20 t machine)
    ht = rng.uniform(0.75, 0.95) * sc
    wt = rng.uniform(0.5, 0.7) * sc
    zt = rng.uniform(1.0, 1.2) * sc
    tb = rng.uniform(0.1, 0.14) * sc
    gap = 0.32 * sc
    cb = rng.uniform(0.22, 0.28) * lt
    tr_piece, (xa, xb), track_top = _track(rng, lt, ht, wt, zt, tb, cb)
    pieces = [tr_piece]
    if rng.random() < 0.35:  # road wheels on the outer face of the track frame, part of the track
        rw = rng.uniform(0.16, 0.22) * ht
        k = int(np.clip(1 + (xb - xa) // (2 * rw + 0.5 * gap), 3, rng.integers(4, 7)))
        zw = zt + 0.35 * wt
        pieces += [_cyl([x, rw + 0.02 * ht, zw - 0.06 * sc], [x, rw + 0.02 * ht, zw + 0.08 * sc], rw, 12)
                   for x in np.linspace(xa, xb, k)]
    track = b.add(_part(*pieces), "track")
    track_r = b.mirror([track], normal=Z)[0]
    b.touch(track, track_r)
    keep = [(np.array([-lt / 2 - tb, -tb, -zt - wt]), np.array([lt / 2 + tb, track_top, zt + wt]))]
    if rng.random() < 0.2:  # dozer blade on push arms into the car body
        x_face = lt / 2 + rng.uniform(0.35, 0.55) * sc
        bp = _blade(x_face, 1.0, zt + wt / 2, -0.5 * tb, rng.uniform(0.65, 0.85) * ht, 0.12 * sc,
                    zt - wt / 2 - 0.15 * sc, 0.9 * cb, 0.45 * ht)
        b.add(_part(bp), "blade", touches=[track, track_r])
        keep.append(_bounds(bp))
    width = 2 * (zt + wt / 2) * rng.uniform(0.9, 1.0)
    y_bottom = track_top + rng.uniform(0.45, 0.6) * sc
    cab, cw, info = _upper(b, rng, [track, track_r], 0.8 * ht, y_bottom, rng.uniform(0.85, 1.0) * lt, width, sc,
                           cw_prob=0.3, rt_max=0.75 * cb)
    keep.append((info["lo"], info["hi"]))
    _dig_arm(b, rng, info["foot"], 1.0, _arm_dims(rng, sc, lt), cab, keep, -tb + 0.05 * sc, gap)
    return b


# --- wheeled -------------------------------------------------------------------------------------
@register("excavator", "wheeled")
def wheeled(rng) -> ShapeBuilder:
    b = ShapeBuilder("excavator", "wheeled")
    sc = rng.uniform(0.85, 1.1)
    big_r = rng.uniform(0.5, 0.6) * sc
    tread = rng.uniform(0.3, 0.36) * big_r
    hw = rng.uniform(0.2, 0.26) * sc
    n_axle = 3 if rng.random() < 0.2 else 2
    step = (2 * big_r + rng.uniform(0.35, 0.5) * sc) if n_axle == 3 else rng.uniform(2.2, 2.8) * sc
    x0 = -step * (n_axle - 1) / 2
    gap = 0.3 * sc
    lc = step * (n_axle - 1) + rng.uniform(0.6, 1.0) * sc
    wc = rng.uniform(0.55, 0.7) * sc  # half width of the frame
    zw = wc + hw + rng.uniform(0.3, 0.4) * sc
    y0, y1 = big_r - 0.25 * sc, big_r + rng.uniform(0.35, 0.5) * sc
    frame = _loft([[[x, y0 + d, -wc + d], [x, y1 - d, -wc + d], [x, y1 - d, wc - d], [x, y0 + d, wc - d]]
                   for x, d in ((-lc / 2, 0.08 * sc), (-lc / 2 + 0.15 * sc, 0), (lc / 2 - 0.15 * sc, 0), (lc / 2, 0.08 * sc))])
    axles = [_cyl([x0 + i * step, big_r, -zw], [x0 + i * step, big_r, zw], 0.11 * sc, 10) for i in range(n_axle)]
    x_back, x_front = x0 - big_r, -x0 + big_r
    keep = [(np.array([x_back, 0.0, -zw - hw]), np.array([x_front, 2 * big_r, zw + hw])),
            (np.array([-lc / 2, y0, -wc]), np.array([lc / 2, y1, wc]))]
    width = 2 * (zw + hw) * rng.uniform(0.92, 1.02)
    y_bottom = max(y1, 2 * big_r) + rng.uniform(0.33, 0.45) * sc
    # the undercarriage (frame, axles) and the upper body on its turntable: one part
    chassis, cw, info = _upper(b, rng, [], y1, y_bottom, rng.uniform(3.3, 3.9) * sc, width, sc, cw_prob=0.3,
                               rt_max=zw - hw - gap, below=[frame, *axles], label="chassis")
    keep.append((info["lo"], info["hi"]))
    # the tyres of one side on their hubs: one part, mirrored to the other side
    tyres = [_moved(_tyre(big_r, tread, hw), None, [x0 + i * step, big_r, zw]) for i in range(n_axle)]
    side = b.add(_part(*tyres), "wheel", touches=[chassis])
    b.mirror([side], normal=Z)
    if rng.random() < 0.25:  # rear dozer blade
        x_face = x_back - rng.uniform(0.35, 0.5) * sc
        bp = _blade(x_face, -1.0, zw + hw, 0.05 * sc, rng.uniform(0.9, 1.1) * big_r, 0.09 * sc, 0.6 * wc,
                    -lc / 2 + 0.1 * sc, 0.5 * (y0 + y1))
        b.add(_part(bp), "blade", touches=[chassis])
    _dig_arm(b, rng, info["foot"], 1.0, _arm_dims(rng, sc, 4.0 * sc), chassis, keep, 0.05 * sc, gap)
    return b


# --- backhoe loader ------------------------------------------------------------------------------
def _loader_bucket(rng, x_back, depth, height, width, teeth: bool):
    """A loader bucket on the ground, mouth towards +x: curved back plate and floor (a sweep of
    the side profile), two side plates, optional teeth."""
    r = height * rng.uniform(0.45, 0.55)
    th = np.radians(np.linspace(180, 270, 6))
    arc = np.stack([x_back + r + r * np.cos(th), r + r * np.sin(th)], 1)  # the back curling into the floor
    top = np.array([[x_back - 0.05 * height, height], [x_back, 0.5 * (height + r)]])
    lip = np.array([[x_back + depth, 0.02 * height]])
    prof = np.vstack([top, arc, lip])
    t_plate = 0.07 * height
    back = _bar(np.column_stack([prof, np.zeros(len(prof))]), width, t_plate, normal=Z)
    side = np.vstack([top, arc, lip, [[x_back + 0.7 * depth, 0.75 * height]]])
    ts = 0.05 * height
    pieces = [back] + [_prism_z(side, z0, z0 + ts) for z0 in (-width / 2, width / 2 - ts)]
    if teeth:
        n_t = int(rng.integers(5, 8))
        tw = 0.4 * width / n_t
        zs = np.linspace(-width / 2 + tw, width / 2 - tw, n_t)
        ring = np.array([[[x, y + a * t, e * w] for a, e in _SQ]
                         for x, y, w, t in ((x_back + depth - 0.05 * height, 0.03 * height, tw / 2, t_plate * 0.6),
                                            (x_back + depth + 0.16 * height, 0.03 * height, tw / 5, t_plate * 0.2))])
        pieces.append(_loft(ring[None] + np.stack([0 * zs, 0 * zs, zs], 1)[:, None, None, :]))
    return _join(pieces)


@register("excavator", "backhoe")
def backhoe(rng) -> ShapeBuilder:
    b = ShapeBuilder("excavator", "backhoe")
    gap = 0.26
    rr = rng.uniform(0.72, 0.85)
    rf = rng.uniform(0.45, 0.55)
    hw_r, hw_f = rng.uniform(0.22, 0.28), rng.uniform(0.14, 0.18)
    xr = -rng.uniform(1.0, 1.2)
    xf = xr + rng.uniform(2.15, 2.5)
    wc = rng.uniform(0.5, 0.6)  # cab half width
    zr = wc + 0.1 + hw_r + rng.uniform(0.3, 0.4)
    zf = rng.uniform(0.72, 0.9)
    ycf = rng.uniform(1.2, 1.35)  # cab floor
    xs = xr - rr - rng.uniform(0.65, 0.8)  # rear end of the frame
    xc0, xc1 = xr - rng.uniform(0.45, 0.6), xr + rng.uniform(0.9, 1.1)  # cab
    xfb = xf + rf + rng.uniform(0.05, 0.2)  # bumper
    # chassis: engine hood, body under the cab, rear frame, axles, loader tower
    whh = rng.uniform(0.36, 0.45)
    hood_top = rng.uniform(1.1, 1.3)
    hood = _loft([[[x, y0, -w], [x, y1, -w], [x, y1, w], [x, y0, w]]
                  for x, y0, y1, w in ((xfb, 0.5, hood_top - 0.15, whh - 0.06), (xfb - 0.15, 0.45, hood_top, whh),
                                       (xc1 + 0.1, 0.45, hood_top + rng.uniform(0.1, 0.25), whh + 0.04))])
    wr = rng.uniform(0.48, 0.55)
    body = _box([xs, 0.5, -wr], [xc1 + 0.15, ycf, wr])
    axles = [_cyl([xf, rf, -zf], [xf, rf, zf], 0.09, 10), _cyl([xr, rr, -zr], [xr, rr, zr], 0.1, 10)]
    xp, yp = xc1 + 0.28, hood_top + rng.uniform(0.05, 0.2)
    za = zf
    tower = _box([xc1 + 0.1, 0.6, -za], [xp + 0.12, yp + 0.1, za])
    # cab on the body, symmetric about z = 0: a glazed cab with a roof, or an open canopy (ROPS)
    hc = rng.uniform(1.3, 1.5)
    roof = _box([xc0 - 0.08, ycf + hc - 0.03, -wc - 0.08], [xc1 - 0.02, ycf + hc + 0.08, wc + 0.08])
    if rng.random() < 0.7:
        cab = [_loft([[[x0, y, -w], [x1, y, -w], [x1, y, w], [x0, y, w]]
                      for y, x0, x1, w in ((ycf - 0.05, xc0, xc1, wc), (ycf + hc, xc0 + 0.05, xc1 - 0.12, wc - 0.03))])]
    else:
        pw = rng.uniform(0.07, 0.1)
        floor = _box([xc0, ycf - 0.05, -wc], [xc1, ycf + 0.06, wc])
        seat = _box([xc0 + 0.2, ycf, -0.25], [xc0 + 0.5, ycf + 0.75, 0.25])
        posts = [_box([x - pw / 2, ycf, sz * (wc - 0.02) - pw / 2], [x + pw / 2, ycf + hc, sz * (wc - 0.02) + pw / 2])
                 for x in (xc0 + 0.06, xc1 - 0.18) for sz in (-1, 1)]
        cab = [floor, seat, *posts]
    # stabilisers on the rear frame, one each side (folded into the chassis)
    sx = xs + rng.uniform(0.15, 0.25)
    pad_z = wr + rng.uniform(0.45, 0.65)
    top = np.array([sx, rng.uniform(0.95, 1.1), wr - 0.02])
    footp = np.array([sx - rng.uniform(0.0, 0.15), 0.12, pad_z])
    mid = top + 0.45 * (footp - top)
    leg = _join([_bar(np.stack([top, mid]), 0.22, 0.2, normal=X), _bar(np.stack([mid - 0.1 * (footp - top), footp]), 0.13, 0.12, normal=X),
                 _box(footp + [-0.2, -0.12, -0.18], footp + [0.2, -0.04, 0.18])])
    legs = [leg, _mirror_z(leg)]
    chassis = b.add(_part(hood, body, *axles, tower, *cab, roof, *legs), "chassis")
    # wheels: the big rear and small front tyre of one side as one part, mirrored
    tyres = [_moved(_tyre(rr, rng.uniform(0.28, 0.34) * rr, hw_r), None, [xr, rr, zr]),
             _moved(_tyre(rf, rng.uniform(0.3, 0.36) * rf, hw_f), None, [xf, rf, zf])]
    side = b.add(_part(*tyres), "wheel", touches=[chassis])
    b.mirror([side], normal=Z)
    # loader: a bucket on a lift frame (two lift arms joined by a cross tube)
    hbl = rng.uniform(0.7, 0.85)
    x_bk = xfb + gap + rng.uniform(0.1, 0.25)
    wbl = 2 * (zf + hw_f) + rng.uniform(0.1, 0.25)
    bucket_l = b.add(_part(_loader_bucket(rng, x_bk, rng.uniform(0.75, 0.9), hbl, wbl, bool(rng.random() < 0.35))), "bucket")
    arm_t, arm_w = rng.uniform(0.2, 0.26), rng.uniform(0.12, 0.16)
    y_over = max(yp, 2 * rf + gap + arm_t)
    p0 = np.array([xp - 0.05, yp])
    p2 = np.array([x_bk + 0.08, hbl * rng.uniform(0.45, 0.6)])
    knee = np.array([xf + rf + 0.6 * gap + arm_t, y_over + rng.uniform(0.0, 0.15)])
    pts = np.vstack([_bezier(p0, np.array([0.5 * (p0[0] + knee[0]), y_over + 0.1]), knee, 5),
                     _bezier(knee, knee + [0.25, -0.2], p2, 5)[1:]])
    clear = np.linalg.norm(pts - [xf, rf], axis=1) - rf - arm_t / 2  # keep clear of the front tyre
    if clear.min() < gap:
        pts[1:, 0] += gap - clear.min() + 0.02
    lift = _bar(np.column_stack([pts, np.full(len(pts), za)]), arm_w, arm_t)
    kc = pts[int(rng.integers(4, 6))]  # the cross tube: at or just past the knee
    tube = _cyl([kc[0], kc[1], -za], [kc[0], kc[1], za], rng.uniform(0.35, 0.45) * arm_t, 12)
    b.add(_part(lift, _mirror_z(lift), tube), "arm", touches=[chassis, bucket_l])
    lo, hi = _bounds(leg)
    keep = [(np.array([xs, 0.0, -wr - 0.1]), np.array([xc1, ycf + hc, wr + 0.1])),
            (np.array([xr - rr, 0.0, -zr - hw_r]), np.array([xr + rr, 2 * rr, zr + hw_r])),
            (lo, hi), (np.array([lo[0], lo[1], -hi[2]]), np.array([hi[0], hi[1], -lo[2]]))]
    dims = dict(l1=rng.uniform(1.5, 1.9), l2=rng.uniform(1.1, 1.5), a1=rng.uniform(58, 80), bend=rng.uniform(75, 105),
                a3=(-rng.uniform(100, 120), -50.0), ls=rng.uniform(1.5, 1.85), boom_w=rng.uniform(0.22, 0.27),
                boom_t=rng.uniform(0.28, 0.36), stick_w=rng.uniform(0.18, 0.22), stick_t=rng.uniform(0.22, 0.28),
                bucket_h=rng.uniform(0.55, 0.7), bucket_w=rng.uniform(0.5, 0.65), teeth=bool(rng.random() < 0.85))
    _dig_arm(b, rng, (xs + 0.12, rng.uniform(0.85, 1.05)), -1.0, dims, chassis, keep, 0.03, gap)
    return b
