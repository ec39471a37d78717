"""Bikes: motorcycle, bicycle (casual), tricycle, mountain bike.

World frame: +y up, +x forward, z lateral; the left–right mirror plane is z = 0. Lengths are in
metres while building (finish() rescales). The fast mesh helpers at the top (lofts of rings of
points, batched tubes, tori) are plain numpy and closed by construction; airplane.py uses them
too.

Part budget (the category averages about 11 parts): bicycle and mountain-bike wheels are one part
each (tyre, rim, hub and the many thin spokes combined, so they look like bicycle wheels); the
tricycle's rear wheels carry their spokes as separate parts — each rear wheel's spokes are a
rotation group about the axle, and the wheel with its spokes is mirrored across z = 0 (nested
symmetry). Clearances are computed from the shape's own extent so that, after normalisation,
every pair that is not attached stays at least check.GAP apart.
"""
from __future__ import annotations

import numpy as np
import trimesh

from . import register
from .base import ShapeBuilder

#: Labels the bike generators use.
LABELS = frozenset({"wheel", "spoke", "frame", "fork", "seat", "handlebar", "pedal", "crank",
                    "engine", "tank", "fender", "exhaust", "basket"})

_Z = np.array([0.0, 0.0, 1.0])
_X = np.array([1.0, 0.0, 0.0])
_Y = np.array([0.0, 1.0, 0.0])


# --- fast closed meshes ---------------------------------------------------------------------
# Builders return raw (vertices (V, 3), faces (F, 3)) pairs ("VF"); part() makes the Trimesh once.
def part(*vfs) -> trimesh.Trimesh:
    """One part mesh from one or more VF pairs (closed pieces may interpenetrate)."""
    v, f = cat(vfs)
    return trimesh.Trimesh(vertices=v, faces=f, process=False)


def cat(vfs):
    """Concatenate VF pairs (or a list of them) into one VF pair."""
    flat = []
    for x in vfs:
        if isinstance(x, list):
            flat.extend(x)
        else:
            flat.append(x)
    vs, fs, off = [], [], 0
    for v, f in flat:
        vs.append(v)
        fs.append(f + off)
        off += len(v)
    return np.concatenate(vs), np.concatenate(fs)


def _cross(a, b):
    return np.stack([a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1], a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2],
                     a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]], -1)


def _signed_volume(v, f) -> float:
    t = v[f]
    return float(np.einsum("ij,ij->i", t[:, 0], _cross(t[:, 1], t[:, 2])).sum() / 6.0)


_TOPO: dict = {}


def _loft_faces(m: int, n: int, closed: bool) -> np.ndarray:
    key = (m, n, closed)
    f = _TOPO.get(key)
    if f is None:
        i = np.arange(m if closed else m - 1)[:, None]
        j = np.arange(n)[None, :]
        a, b = i * n + j, i * n + (j + 1) % n
        c, d = ((i + 1) % m) * n + j, ((i + 1) % m) * n + (j + 1) % n
        fl = [np.stack([a, b, d], -1).reshape(-1, 3), np.stack([a, d, c], -1).reshape(-1, 3)]
        if not closed:
            k = m * n
            jj = np.arange(n)
            jn = (jj + 1) % n
            fl.append(np.stack([np.full(n, k), jn, jj], -1))
            fl.append(np.stack([np.full(n, k + 1), (m - 1) * n + jj, (m - 1) * n + jn], -1))
        f = _TOPO[key] = np.concatenate(fl).astype(np.int64)
    return f


def loft(rings, closed: bool = False, cap0=None, cap1=None, outward: bool | None = None):
    """Closed VF through rings (m, n, 3) of n points each: side faces between consecutive rings;
    ``closed`` joins the last ring to the first (a torus), otherwise both ends are capped by a fan
    to ``cap0`` / ``cap1`` (default: the ring's centroid; give a point for a tip). Rings should be
    simple and star-shaped about their centroid. Faces are wound outward: ``outward`` True/False
    says the rings' order already gives outward/inward faces (rings counter-clockwise about the
    direction they advance in are outward); None tests the signed volume."""
    r = np.asarray(rings, float)
    m, n = r.shape[:2]
    v = r.reshape(-1, 3)
    if not closed:
        v = np.concatenate([v, np.asarray(r[0].mean(0) if cap0 is None else cap0, float)[None],
                            np.asarray(r[-1].mean(0) if cap1 is None else cap1, float)[None]])
    f = _loft_faces(m, n, closed)
    if outward is None:
        outward = _signed_volume(v, f) > 0
    return v, (f if outward else f[:, ::-1])


def _unit(v):
    return v / np.linalg.norm(v)


def _basis(t):
    """Two unit vectors (u, w) perpendicular to the unit vector t with u × w = t (u lies in the
    plane ⟂ z when it can, so rings of bars in the z = 0 plane are mirror-symmetric about it)."""
    ref = _Z if abs(t[2]) < 0.9 else _Y
    u = _unit(_cross(ref, t))
    return u, _cross(t, u)


_TRIG: dict = {}


def _trig(n: int, phase: float = 0.0):
    key = (n, phase)
    cs = _TRIG.get(key)
    if cs is None:
        th = phase + 2 * np.pi * np.arange(n) / n
        cs = _TRIG[key] = (np.cos(th)[:, None], np.sin(th)[:, None])
    return cs


def circle(center, u, w, ru, rw=None, n: int = 8, phase: float = 0.0):
    """(n, 3) points of an ellipse center + ru cos θ u + rw sin θ w."""
    c, s = _trig(n, phase)
    return np.asarray(center, float) + ru * c * u + (ru if rw is None else rw) * s * w


def tubes(p0s, p1s, r0s, r1s=None, n: int = 8):
    """Straight round bars p0s[i] → p1s[i] (radius r0s[i] → r1s[i]) as one VF, vectorised."""
    p0s, p1s = np.atleast_2d(np.asarray(p0s, float)), np.atleast_2d(np.asarray(p1s, float))
    k = len(p0s)
    r0s = np.broadcast_to(np.asarray(r0s, float), (k,))
    r1s = r0s if r1s is None else np.broadcast_to(np.asarray(r1s, float), (k,))
    t = p1s - p0s
    t = t / np.linalg.norm(t, axis=1, keepdims=True)
    ref = np.where(np.abs(t[:, 2:3]) < 0.9, _Z, _Y)
    u = _cross(ref, t)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    w = _cross(t, u)
    c, s = _trig(n)
    ring = c[None] * u[:, None] + s[None] * w[:, None]  # (k, n, 3), counter-clockwise about t
    v = np.concatenate([p0s[:, None] + r0s[:, None, None] * ring, p1s[:, None] + r1s[:, None, None] * ring,
                        p0s[:, None], p1s[:, None]], 1).reshape(-1, 3)
    f1 = _loft_faces(2, n, False)
    f = (f1[None] + (2 * n + 2) * np.arange(k)[:, None, None]).reshape(-1, 3)
    return v, f


def tube(p0, p1, r0: float, r1: float | None = None, n: int = 8):
    """A (tapered) round bar from p0 to p1."""
    return tubes([p0], [p1], [r0], None if r1 is None else [r1], n)


class Bars:
    """Collects straight bars and builds them in one vectorised call."""

    def __init__(self, n: int = 8):
        self.n, self.p0, self.p1, self.r0, self.r1 = n, [], [], [], []

    def add(self, p0, p1, r0: float, r1: float | None = None) -> None:
        self.p0.append(p0)
        self.p1.append(p1)
        self.r0.append(r0)
        self.r1.append(r0 if r1 is None else r1)

    def vf(self):
        return tubes(self.p0, self.p1, self.r0, self.r1, self.n)


def polytube(path, radii, n: int = 8):
    """A round bar along a polyline (N, 3); radii: a number or (N,) per point."""
    path = np.asarray(path, float)
    radii = np.broadcast_to(np.asarray(radii, float), (len(path),))
    seg = np.diff(path, axis=0)
    seg /= np.linalg.norm(seg, axis=1, keepdims=True)
    tang = np.concatenate([seg[:1], seg[:-1] + seg[1:], seg[-1:]])
    tang /= np.linalg.norm(tang, axis=1, keepdims=True)
    u, _ = _basis(tang[0])
    c, s = _trig(n)
    rings = np.empty((len(path), n, 3))
    for i, (p, t, r) in enumerate(zip(path, tang, radii)):
        u = _unit(u - (u @ t) * t)
        rings[i] = p + r * (c * u + s * _cross(t, u))
    return loft(rings, outward=True)


def torus_z(center, major: float, minor: float, n_major: int = 24, n_minor: int = 8, z_offset: float = 0.0):
    """Torus about the z axis through ``center`` (a tyre in the xy-plane), shifted by z_offset."""
    c = np.asarray(center, float) + z_offset * _Z
    cm, sm = _trig(n_major)
    cn, sn = _trig(n_minor)
    radial = np.concatenate([cm, sm, np.zeros_like(cm)], 1)  # (M, 3)
    rings = c + (major + minor * cn.T)[:, :, None] * radial[:, None, :] + (minor * sn.T)[:, :, None] * _Z
    return loft(rings, closed=True, outward=False)


def disc_z(center, radius: float, z0: float, z1: float, n: int = 16):
    """Cylinder along z from z0 to z1 (> z0, relative to center) of the given radius."""
    c = np.asarray(center, float)
    return loft([circle(c + z0 * _Z, _X, _Y, radius, n=n), circle(c + z1 * _Z, _X, _Y, radius, n=n)], outward=True)


_SQ = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], float)


def obox(center, axes, half):
    """Oriented box: axes (3, 3) rows are unit directions, half (3,) half-lengths."""
    c = np.asarray(center, float)
    ax = np.asarray(axes, float) * np.asarray(half, float)[:, None]
    return loft([c + k * ax[0] + _SQ[:, :1] * ax[1] + _SQ[:, 1:] * ax[2] for k in (-1.0, 1.0)])


def box_at(center, size):
    return obox(center, np.eye(3), 0.5 * np.asarray(size, float))


def rrect(center, u, w, a: float, b: float, r: float, n_corner: int = 3):
    """(4·n_corner, 3) points of a rounded rectangle (half sizes a along u, b along w, corner r)."""
    r = min(r, 0.95 * a, 0.95 * b)
    pts = []
    for k, (sx, sy) in enumerate(((1, 1), (-1, 1), (-1, -1), (1, -1))):
        a0 = k * np.pi / 2
        for j in range(n_corner):
            t = a0 + (np.pi / 2) * j / (n_corner - 1)
            pts.append((sx * (a - r) + r * np.cos(t), sy * (b - r) + r * np.sin(t)))
    pts = np.asarray(pts)
    return np.asarray(center, float) + pts[:, :1] * u + pts[:, 1:] * w


def saddle(center, length: float, width: float, nose: float, height: float, n: int = 10, back: float = 0.0):
    """A bicycle-style saddle along x centred at ``center`` (bottom at about center.y): ``width``
    at the rear, ``nose`` at the front; rings in the yz-plane (mirror-symmetric about z = 0)."""
    c = np.asarray(center, float)
    ts = np.array([0.0, 0.08, 0.3, 0.55, 0.8, 1.0])
    wid = np.array([0.8 * width, width, 0.95 * width, 0.5 * (width + nose), 1.05 * nose, 0.8 * nose])
    hgt = np.interp(ts, [0, 0.08, 0.5, 1.0], [0.7 * height + back, height + back, height, 0.75 * height])
    cs, sn = _trig(n)
    cs, sn = cs[:, 0], sn[:, 0]
    lower = np.where(sn < 0, 0.8, 1.0)
    rings = [np.stack([np.full(n, c[0] - 0.5 * length + t * length), c[1] + 0.5 * h_ + 0.5 * h_ * sn * lower,
                       c[2] + 0.5 * w_ * cs], 1) for t, w_, h_ in zip(ts, wid, hgt)]
    return loft(rings)


# --- small geometry helpers ---------------------------------------------------------------------
def _p(x, y, z=0.0):
    return np.array([x, y, z], float)


def _seg_dist(p, a, b) -> float:
    """Distance from point p to segment ab."""
    p, a, b = (np.asarray(q, float) for q in (p, a, b))
    d = b - a
    t = np.clip(np.dot(p - a, d) / max(np.dot(d, d), 1e-12), 0.0, 1.0)
    return float(np.linalg.norm(p - (a + t * d)))


def _pts_seg_dist(pts, a, b) -> float:
    """Least distance from points (N, 3) to segment ab."""
    pts = np.asarray(pts, float)
    d = np.asarray(b, float) - np.asarray(a, float)
    t = np.clip((pts - a) @ d / max(d @ d, 1e-12), 0.0, 1.0)
    return float(np.linalg.norm(pts - (a + t[:, None] * d), axis=1).min())


def _clearance(total_extent: float, safety: float = 1.35) -> float:
    """Build-unit distance that stays ≥ check.GAP (0.03 at extent 1.4) after normalisation."""
    return safety * 0.03 * total_extent / 1.4


def _arc(center, radius, th0, th1, k=14):
    th = np.linspace(th0, th1, k)
    c = np.asarray(center, float)
    return np.stack([c[0] + radius * np.cos(th), c[1] + radius * np.sin(th), np.full(k, c[2])], 1)


def _fender(center, radius, th0, th1, width, thick=0.004, k=14):
    """A curved mudguard strip over a wheel (arc about the z axis through center, width along z)."""
    th = np.linspace(th0, th1, k)
    c = np.asarray(center, float)
    rings = []
    for t in th:
        rad = np.array([np.cos(t), np.sin(t), 0.0])
        rings.append(c + radius * rad + _SQ[:, :1] * (0.5 * thick) * rad + _SQ[:, 1:] * (0.5 * width) * _Z)
    return loft(rings)


def _bezier(p0, p1, p2, k=8):
    t = np.linspace(0, 1, k)[:, None]
    return (1 - t) ** 2 * p0 + 2 * (1 - t) * t * p1 + t ** 2 * p2


def _spoked_wheel(center, R, rt, hub_half, n_spokes, rng, rim_r=0.006, spoke_r=0.0018, extras=()):
    """A bicycle wheel as one VF: torus tyre, rim ring, hub with flanges and thin laced spokes."""
    c = np.asarray(center, float)
    rim_R = R - 2 * rt - 0.2 * rim_r
    fl = min(0.03, hub_half - 0.006)
    parts = [torus_z(c, R - rt, rt, 24, 8), torus_z(c, rim_R, rim_r, 24, 4), disc_z(c, 0.017, -hub_half, hub_half, 10),
             disc_z(c, 0.026, -fl - 0.003, -fl + 0.003, 12), disc_z(c, 0.026, fl - 0.003, fl + 0.003, 12)]
    ang = rng.uniform(0, 2 * np.pi) + 2 * np.pi * np.arange(n_spokes) / n_spokes
    idx = np.arange(n_spokes)
    side = np.where(idx % 2 == 0, fl, -fl)
    a0 = ang + np.where(idx % 4 < 2, 0.35, -0.35)  # crossed lacing
    p0 = c + np.stack([0.024 * np.cos(a0), 0.024 * np.sin(a0), side], 1)
    p1 = c + np.stack([(rim_R + 0.3 * rim_r) * np.cos(ang), (rim_R + 0.3 * rim_r) * np.sin(ang), np.zeros(n_spokes)], 1)
    parts.append(tubes(p0, p1, spoke_r, n=4))
    return parts + list(extras)


# --- bicycle and mountain bike ----------------------------------------------------------------
def _pedal_bike(rng: np.random.Generator, mtb: bool) -> ShapeBuilder:
    U = rng.uniform
    b = ShapeBuilder("bike", "mountain-bike" if mtb else "bicycle")
    if mtb:
        R, rt, wb, cs, drop = U(0.355, 0.375), U(0.029, 0.036), U(1.08, 1.2), U(0.425, 0.45), U(0.02, 0.045)
        st_a, st_len, ha, off, ht_len = np.radians(U(72, 75)), U(0.40, 0.47), np.radians(U(65, 69)), U(0.04, 0.052), U(0.10, 0.14)
        r_tt, r_dt, r_st, r_ht = U(0.016, 0.02), U(0.02, 0.026), 0.016, 0.024
    else:
        R, rt, wb, cs, drop = U(0.33, 0.35), U(0.017, 0.023), U(1.02, 1.12), U(0.44, 0.47), U(0.05, 0.075)
        st_a, st_len, ha, off, ht_len = np.radians(U(70, 74)), U(0.46, 0.56), np.radians(U(68, 72)), U(0.04, 0.055), U(0.12, 0.18)
        r_tt, r_dt, r_st, r_ht = U(0.013, 0.016), U(0.015, 0.018), 0.015, 0.019
    fenders = (not mtb) and rng.random() < 0.35
    want_basket = (not mtb) and rng.random() < 0.4
    L = wb + 2 * R + (0.12 if fenders else 0.03)
    clr = _clearance(L)

    A_r, A_f = _p(0, R), _p(wb, R)
    BB = _p(cs, R - drop)
    st_dir = _p(-np.cos(st_a), np.sin(st_a))
    ST_top = BB + st_len * st_dir
    h = _p(-np.cos(ha), np.sin(ha))  # steering axis, pointing up and back
    nf = _p(np.sin(ha), np.cos(ha))  # perpendicular, forward

    def Q(s):
        return A_f - off * nf + s * h

    z_ax = 0.067 if mtb else 0.065
    Rfe = R + clr + 0.004  # fender radius
    if mtb:
        z_fa = rt + 0.03
        s_arch = R + 0.045
        s_c = s_arch + U(0.08, 0.12)
        crown_h = 0.035
    else:
        z_fa = max(0.05, rt + 0.025)
        crown_h = 0.03
        # with a fender, the crown sits on it (the fender touches the fork there) and the head
        # tube starts higher up, clear of the fender; the steerer joins fork and frame
        c_crown = clr + 0.003 if fenders else clr + 0.008 + U(0.0, 0.02)
        s_c = np.sqrt((R + c_crown + crown_h / 2) ** 2 - off ** 2)
    s_hb = s_c + (crown_h / 2 + clr - crown_h + 0.012 if fenders else 0.006)  # head tube bottom
    # keep the down tube clear of the front tyre or fender (raise the head if needed)
    while _seg_dist(A_f, Q(s_hb + 0.03), BB) - (Rfe + 0.002 if fenders else R) - r_dt < clr + 0.006:
        s_c += 0.01
        s_hb += 0.01
    s_ht_top = s_hb + ht_len
    HT_bot, HT_top = Q(s_hb), Q(s_ht_top)
    r_stem = 0.016 if mtb else 0.014
    if mtb:
        a_s, l_s, w, sweep, rise = np.radians(U(-5, 15)), U(0.05, 0.08), U(0.34, 0.39), U(0.015, 0.04), U(0.0, 0.04)
    else:
        a_s, l_s, w, sweep, rise = np.radians(U(10, 40)), U(0.08, 0.12), U(0.26, 0.31), U(0.10, 0.18), U(0.02, 0.07)
    stem_d = _p(np.cos(a_s), np.sin(a_s))
    # the stem stays clear of the head tube's top rim
    s_st = s_ht_top + clr + r_stem + (U(0.0, 0.03) if mtb else U(0.02, 0.11))
    rim = circle(HT_top, _Z, nf, r_ht, n=8)
    while _pts_seg_dist(rim, Q(s_st - 0.012), Q(s_st - 0.012) + l_s * stem_d) - r_stem < clr + 0.003:
        s_st += 0.005

    # --- frame
    fr = Bars(10)
    fr.add(HT_bot, HT_top, r_ht)
    fr.add(Q(s_hb + 0.03), BB, r_dt)
    fr.add(BB, ST_top, r_st)
    extra = [disc_z(BB, 0.021, -0.036, 0.036, 10)]
    low_tube = None
    if (not mtb) and rng.random() < 0.5:  # step-through
        f_ht, sag = U(0.45, 0.7), U(0.03, 0.08)
        p1 = BB + U(0.3, 0.45) * st_len * st_dir
        keep = (Rfe + 0.002 if fenders else R) + clr + r_tt + 0.006  # clear of the front tyre / fender
        while True:
            p0 = Q(s_hb + f_ht * ht_len)
            low_tube = _bezier(p0, 0.5 * (p0 + p1) - _p(0, sag), p1, 6)
            if np.linalg.norm(low_tube - A_f, axis=1).min() >= keep or f_ht >= 0.9:
                break
            sag *= 0.6
            f_ht += 0.05
        extra.append(polytube(low_tube, r_tt, n=8))
    else:
        fr.add(BB + st_len * (U(0.88, 0.95) if not mtb else U(0.7, 0.82)) * st_dir, Q(s_ht_top - 0.025), r_tt)
    ss_top = ST_top - 0.035 * st_dir
    r_cs, r_ss = (0.012, 0.010) if mtb else (0.010, 0.008)
    for sgn in (-1, 1):
        fr.add(BB + sgn * 0.03 * _Z, A_r + sgn * z_ax * _Z, r_cs)
        fr.add(ss_top + sgn * 0.02 * _Z, A_r + sgn * z_ax * _Z, r_ss)
    if mtb and rng.random() < 0.45:  # rear shock from the top tube to the seat stays
        tt0 = BB + st_len * 0.76 * st_dir
        fr.add(0.5 * (tt0 + Q(s_ht_top)) - 0.1 * (Q(s_ht_top) - tt0), ss_top + 0.35 * (A_r - ss_top), 0.02)
    bridge = None
    if fenders:  # a bridge between the seat stays where they cross the fender radius
        d = A_r - ss_top
        a = ss_top - A_r
        aa, bb_, cc = d[:2] @ d[:2], 2 * (a[:2] @ d[:2]), a[:2] @ a[:2] - Rfe ** 2
        t = (-bb_ - np.sqrt(bb_ ** 2 - 4 * aa * cc)) / (2 * aa)
        bridge = ss_top + t * d
        zb = 0.02 + t * (z_ax - 0.02)
        fr.add(bridge - zb * _Z, bridge + zb * _Z, 0.006)
    frame = b.add(part(fr.vf(), extra), "frame")

    # --- rear wheel, fork, front wheel
    n_sp = int(rng.choice([16, 18, 20]) if not mtb else rng.choice([16, 20]))
    hub_f, hub_r = z_fa + 0.006, z_ax + 0.006
    ex_f, ex_r = [], [disc_z(A_r, 0.045, 0.035, 0.058, 12)]  # cassette
    if mtb:  # disc-brake rotors
        ex_f.append(disc_z(A_f, U(0.07, 0.085), -hub_f + 0.012, -hub_f + 0.015, 16))
        ex_r.append(disc_z(A_r, U(0.07, 0.08), -hub_r + 0.012, -hub_r + 0.015, 16))
    rim_r = 0.009 if mtb else 0.006
    b.add(part(_spoked_wheel(A_r, R, rt, hub_r, n_sp, rng, rim_r=rim_r, extras=ex_r)), "wheel", touches=[frame])
    fb = Bars(10)
    if mtb:  # suspension fork: lowers, stanchions, arch, crown, steerer
        def lg(s):
            return A_f + s * h
        for sgn in (-1, 1):
            zz = sgn * z_fa * _Z
            fb.add(lg(-0.025) + zz, lg(s_arch) + zz, 0.022)
            fb.add(lg(s_arch - 0.07) + zz, lg(s_c) + zz, 0.016)
        zs = np.linspace(-z_fa, z_fa, 7)
        arch = polytube(np.array([lg(s_arch - 0.012) + 0.025 * nf * (1 - (z / z_fa) ** 2) + z * _Z for z in zs]), 0.011)
        crown = obox(0.5 * (Q(s_c) + lg(s_c)), [nf, h, _Z], [0.5 * off + 0.025, 0.5 * crown_h, z_fa + 0.02])
        fb.add(Q(s_c - 0.01), Q(s_st), 0.0145)
        fork_vf = [fb.vf(), arch, crown]
    else:  # rigid fork with raked blades
        fb.add(Q(s_c - 0.01), Q(s_st), 0.012)
        fork_vf = [fb.vf(), disc_z(Q(s_c), crown_h / 2, -z_fa - 0.012, z_fa + 0.012, 10)]
        ts = np.linspace(0, 1, 7)
        for sgn in (-1, 1):
            path = np.array([Q(s_c * (1 - t)) + off * nf * t ** 2 + sgn * z_fa * _Z for t in ts])
            fork_vf.append(polytube(path, np.linspace(0.012, 0.008, 7), n=8))
    fork = b.add(part(fork_vf), "fork", touches=[frame])
    b.add(part(_spoked_wheel(A_f, R, rt, hub_f, n_sp, rng, rim_r=rim_r, extras=ex_f)), "wheel", touches=[fork])

    # --- handlebar: stem, bar, grips
    top = Q(s_st - 0.012)
    C = top + l_s * stem_d
    zs = np.linspace(-w, w, 13)
    u = np.clip((np.abs(zs) / w - 0.25) / 0.75, 0, 1)
    sm = u * u * (3 - 2 * u)
    if mtb:
        bar = np.stack([C[0] - sweep * sm, C[1] + rise * np.clip(np.abs(zs) / 0.09, 0, 1), zs], 1)
    else:
        bar = np.stack([C[0] - sweep * sm ** 1.5, C[1] + rise * sm, zs], 1)
    hb_ = Bars(8)
    hb_.add(top, C, r_stem)
    for end, prev in ((bar[0], bar[1]), (bar[-1], bar[-2])):
        d = _unit(end - prev)
        hb_.add(end - 0.12 * d, end + 0.005 * d, 0.017)
    handle = b.add(part(hb_.vf(), polytube(bar, 0.011, n=8)), "handlebar", touches=[fork])

    # --- fender geometry (before the seat, which must clear the rear one)
    wf = 2 * rt + 0.03
    z_ring, t_ring = 0.062, 0.005
    zgap = z_ring - t_ring / 2
    if mtb:
        rc = U(0.07, 0.085)
    else:
        rc = U(0.085, 0.1)
    # chainring radius: stay clear of the rear tyre (whose tube centre circle has radius R - rt)
    need = (clr + 0.004 + rt) ** 2 - zgap ** 2
    rc = min(rc, np.linalg.norm((BB - A_r)[:2]) - (R - rt) - (np.sqrt(need) if need > 0 else 0.0))
    if fenders:
        th_b = np.arctan2((bridge - A_r)[1], (bridge - A_r)[0])
        r0 = th_b - np.radians(U(5, 20))
        while r0 < th_b - 0.02:  # keep the front end clear of the chainring
            q = A_r + Rfe * _p(np.cos(r0), np.sin(r0))
            if np.hypot(max(np.linalg.norm((q - BB)[:2]) - rc, 0.0), max(zgap - wf / 2, 0.0)) >= clr + 0.004:
                break
            r0 += 0.03
        r1 = np.radians(U(190, 215))

    # --- seat: post and saddle
    if mtb:
        sl, sw, sn, sh = U(0.26, 0.28), U(0.13, 0.15), U(0.035, 0.045), U(0.03, 0.04)
    else:
        sl, sw, sn, sh = U(0.24, 0.27), U(0.19, 0.25), U(0.05, 0.065), U(0.05, 0.07)
    post_len = U(0.08, 0.18) if mtb else U(0.10, 0.24)
    low_y = (A_r[1] + Rfe + 0.002) if fenders else (A_r[1] + R)  # top of the rear fender / tyre
    while True:
        P_top = ST_top + post_len * st_dir
        cen = P_top + _p(0.03 * sl, -0.006)
        if cen[1] + 0.05 * sh - low_y >= clr + 0.006 or post_len > 0.4:
            break
        post_len += 0.02
    b.add(part(tube(ST_top - 0.07 * st_dir, P_top, r_st - 0.003), saddle(cen, sl, sw, sn, sh)), "seat", touches=[frame])

    # --- crank (spindle, two arms, chainring) and mirrored pedals
    zc = 0.088 if mtb else 0.085
    alpha = np.radians(U(-35, 35))
    arm_end = BB + U(0.165, 0.175) * _p(np.cos(alpha), np.sin(alpha))
    cb = Bars(6)
    for sgn in (-1, 1):
        cb.add(BB + sgn * zc * _Z, arm_end + sgn * zc * _Z, 0.011)
    crank = b.add(part(cb.vf(), disc_z(BB, 0.011, -zc - 0.008, zc + 0.008, 8),
                       disc_z(BB, rc, z_ring - t_ring / 2, z_ring + t_ring / 2, 20)), "crank", touches=[frame])
    pw = U(0.08, 0.1) if mtb else U(0.07, 0.085)
    pz0 = zc + 0.006
    block = box_at(arm_end + (pz0 + 0.012 + pw / 2) * _Z, [0.1 if mtb else 0.09, 0.018 if mtb else 0.024, pw])
    pedal = b.add(part(tube(arm_end + (zc - 0.005) * _Z, arm_end + (pz0 + 0.016) * _Z, 0.007, n=6), block),
                  "pedal", touches=[crank])
    b.mirror([pedal])

    # --- fenders (city bikes): front one on stays to the fork blades, rear one on the bridge
    if fenders:
        e = _unit(Q(s_c) - A_f)
        th_e = np.arctan2(e[1], e[0])
        th0 = np.radians(U(0, 25))
        th1 = np.radians(U(150, 175))
        segs = [(Q(s_hb + 0.03), BB, r_dt)]
        if low_tube is not None:
            segs += [(low_tube[i], low_tube[i + 1], r_tt) for i in range(len(low_tube) - 1)]
        while th1 > th_e + 0.3:  # trim the rear end clear of the down tube (and a low top tube)
            arc = _arc(A_f, Rfe + 0.002, th_e, th1, 40)
            if min(_pts_seg_dist(arc, a_, b_) - r_ for a_, b_, r_ in segs) >= clr + 0.006:
                break
            th1 -= 0.05
        fvf = [_fender(A_f, Rfe, th0, th1, wf)]
        gap_c = np.linalg.norm(Q(s_c) - A_f) - crown_h / 2 - Rfe
        if gap_c > -0.002:  # a strut up into the crown
            fvf.append(tube(A_f + (Rfe - 0.001) * e, Q(s_c) - (crown_h / 2 - 0.005) * e, 0.006, n=6))
        b.add(part(fvf), "fender", touches=[fork])
        b.add(part(_fender(A_r, Rfe, r0, r1, wf)), "fender", touches=[frame])

    # --- basket on the handlebar (city bikes)
    if want_basket:
        db, wz = U(0.24, 0.32), U(0.28, 0.34)
        x0 = C[0] + 0.004
        y_top = C[1] + U(0.0, 0.03)
        tyre_top = A_f[1] + (Rfe + 0.004 if fenders else R)
        hb = min(U(0.18, 0.26), y_top - tyre_top - clr - 0.006)
        # the rear wall stays clear of the steerer / head tube axis
        wall = np.array([_p(x0 - 0.004, y_top - hb), _p(x0 - 0.004, y_top)])
        if hb >= 0.12 and _pts_seg_dist(wall, Q(s_c), Q(s_st)) - r_ht >= clr + 0.004:
            t = 0.008
            cx, ym = x0 + db / 2, y_top - hb / 2
            bp = [box_at(_p(cx, y_top - hb + t / 2), [db, t, wz]), box_at(_p(x0 + t / 2, ym), [t, hb, wz]),
                  box_at(_p(x0 + db - t / 2, ym), [t, hb, wz]), box_at(_p(cx, ym, wz / 2 - t / 2), [db, hb, t]),
                  box_at(_p(cx, ym, -wz / 2 + t / 2), [db, hb, t])]
            b.add(part(bp), "basket", touches=[handle])
    return b


@register("bike", "bicycle")
def bicycle(rng: np.random.Generator) -> ShapeBuilder:
    return _pedal_bike(rng, mtb=False)


@register("bike", "mountain-bike")
def mountain_bike(rng: np.random.Generator) -> ShapeBuilder:
    return _pedal_bike(rng, mtb=True)
