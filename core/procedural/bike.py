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

from . import register
from .base import ShapeBuilder
from .meshkit import cross as _cross, part

#: Labels the bike generators use.
LABELS = frozenset({"wheel", "spoke", "frame", "fork", "seat", "handlebar", "pedal", "crank",
                    "engine", "tank", "fender", "exhaust", "basket"})

_Z = np.array([0.0, 0.0, 1.0])
_X = np.array([1.0, 0.0, 0.0])
_Y = np.array([0.0, 1.0, 0.0])


# --- fast closed meshes ---------------------------------------------------------------------
# Builders return raw (vertices (V, 3), faces (F, 3)) pairs ("VF"); part() makes the Trimesh once.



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
        v = np.concatenate([v, np.asarray(r[0].sum(0) / n if cap0 is None else cap0, float)[None],
                            np.asarray(r[-1].sum(0) / n if cap1 is None else cap1, float)[None]])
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
    for i in range(len(path)):
        t = tang[i]
        u = u - (u @ t) * t
        u = u / np.sqrt(u @ u)
        rings[i] = path[i] + radii[i] * (c * u + s * _cross(t, u))
    return loft(rings, outward=True)


def mirror_vf(vf):
    """The mirror image of a VF across z = 0 (faces re-wound outward)."""
    v, f = vf
    return v * np.array([1.0, 1.0, -1.0]), f[:, ::-1]


def sym_polytube(half_path, radii, n: int = 8):
    """A bar that is exactly mirror-symmetric about z = 0: a polytube along ``half_path``
    (starting on z = 0) and its mirror image."""
    h = polytube(half_path, radii, n)
    return [h, mirror_vf(h)]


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


_RR: dict = {}


def rrect(center, u, w, a: float, b: float, r: float, n_corner: int = 3):
    """(4·n_corner, 3) points of a rounded rectangle (half sizes a along u, b along w, corner r)."""
    r = min(r, 0.95 * a, 0.95 * b)
    tmpl = _RR.get(n_corner)
    if tmpl is None:
        t = np.concatenate([k * np.pi / 2 + (np.pi / 2) * np.arange(n_corner) / (n_corner - 1) for k in range(4)])
        sg = np.repeat(np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]], float), n_corner, axis=0)
        tmpl = _RR[n_corner] = (sg, np.stack([np.cos(t), np.sin(t)], 1))
    sg, cs = tmpl
    pts = sg * np.array([a - r, b - r]) + r * cs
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
    handle = b.add(part(hb_.vf(), sym_polytube(bar[6:], 0.011, n=8)), "handlebar", touches=[fork])

    # --- fender geometry (before the seat, which must clear the rear one)
    wf = 2 * rt + 0.03
    z_ring, t_ring = (0.078 if mtb else 0.062), 0.005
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
            if (np.hypot(max(np.linalg.norm((q - BB)[:2]) - rc, 0.0), max(zgap - wf / 2, 0.0)) >= clr + 0.004
                    and _seg_dist(q, ST_top - 0.02 * st_dir, ST_top + 0.3 * st_dir) - r_st >= clr + 0.006):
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
    b.add(part(tube(ST_top - 0.02 * st_dir, P_top, r_st - 0.003), saddle(cen, sl, sw, sn, sh)), "seat", touches=[frame])

    # --- crank (spindle, two arms, chainring) and mirrored pedals
    zc = 0.098 if mtb else 0.085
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

    # --- basket on the handlebar (city bikes), on a bracket ahead of the steering axis
    if want_basket:
        db, wz = U(0.24, 0.32), U(0.28, 0.34)
        y_top = C[1] + U(-0.01, 0.02)
        tyre_top = A_f[1] + (Rfe + 0.004 if fenders else R)
        hb = min(U(0.18, 0.26), y_top - tyre_top - clr - 0.006)
        x0 = C[0] + 0.012
        while _pts_seg_dist(np.array([_p(x0, y_top - hb), _p(x0, y_top)]), Q(s_c), Q(s_st)) - r_ht < clr + 0.006:
            x0 += 0.01
        if hb >= 0.12 and x0 - C[0] < 0.16:
            t = 0.008
            cx, ym = x0 + db / 2, y_top - hb / 2
            bp = [box_at(_p(cx, y_top - hb + t / 2), [db, t, wz]), box_at(_p(x0 + t / 2, ym), [t, hb, wz]),
                  box_at(_p(x0 + db - t / 2, ym), [t, hb, wz]), box_at(_p(cx, ym, wz / 2 - t / 2), [db, hb, t]),
                  box_at(_p(cx, ym, -wz / 2 + t / 2), [db, hb, t])]
            br = Bars(6)
            for sgn in (-1, 1):
                p_bar = bar[6 + sgn * 2] if not mtb else C
                br.add(p_bar, _p(x0 + 0.006, p_bar[1], p_bar[2]), 0.006)
            b.add(part(bp, br.vf()), "basket", touches=[handle])
    return b


@register("bike", "bicycle")
def bicycle(rng: np.random.Generator) -> ShapeBuilder:
    return _pedal_bike(rng, mtb=False)


@register("bike", "mountain-bike")
def mountain_bike(rng: np.random.Generator) -> ShapeBuilder:
    return _pedal_bike(rng, mtb=True)


# --- motorcycle -------------------------------------------------------------------------------
def _cast_wheel(center, R, rt, hub_half, k, rng, discs=(), sprocket=None):
    """A motorcycle wheel as one VF: fat torus tyre, rim, hub, k cast spokes, brake discs."""
    c = np.asarray(center, float)
    rim_R = R - 2 * rt - 0.006
    parts = [torus_z(c, R - rt, rt, 24, 8), torus_z(c, rim_R, 0.016, 24, 6), disc_z(c, 0.055, -hub_half, hub_half, 12)]
    ang = rng.uniform(0, 2 * np.pi) + 2 * np.pi * np.arange(k) / k
    rad = np.stack([np.cos(ang), np.sin(ang), np.zeros(k)], 1)
    tan_ = np.stack([-np.sin(ang), np.cos(ang), np.zeros(k)], 1)
    sweep = rng.uniform(-0.25, 0.25)  # curved-looking (offset) cast spokes
    parts.append(tubes(c + 0.045 * rad, c + (rim_R + 0.006) * rad + sweep * 0.1 * tan_, 0.013, 0.01, n=6))
    for zc_, rd in discs:
        parts.append(disc_z(c, rd, zc_ - 0.003, zc_ + 0.003, 20))
    if sprocket is not None:
        parts.append(disc_z(c, sprocket[1], sprocket[0] - 0.004, sprocket[0] + 0.004, 16))
    return parts


def _crankcase(x0, x1, y0, y1, half_w, n_corner=3):
    """Engine crankcase: a rounded block lofted along z, bevelled at the sides."""
    cx, cy, a, bb = 0.5 * (x0 + x1), 0.5 * (y0 + y1), 0.5 * (x1 - x0), 0.5 * (y1 - y0)
    rings = []
    for z, s in ((-half_w, 0.85), (-half_w + 0.025, 1.0), (half_w - 0.025, 1.0), (half_w, 0.85)):
        rings.append(rrect(_p(cx, cy, z), _X, _Y, a * s, bb * s, 0.05 * s, n_corner))
    return loft(rings)


def _finned_cylinder(base, axis, half, height, fins: int):
    """A square air-cooled cylinder barrel with cooling fins, from base along axis."""
    axis = _unit(axis)
    side = _unit(_cross(_Z, axis))
    rings = []
    for i in range(2 * fins + 1):
        t = height * i / (2 * fins)
        hw = half * (1.22 if i % 2 else 1.0)
        for dt in ((-0.006, 0.006) if i % 2 else (0.0,)):
            rings.append(rrect(base + (t + dt) * axis, side, _Z, hw, hw * 1.05, 0.25 * hw, 2))
    return loft(rings)


@register("bike", "motorcycle")
def motorcycle(rng: np.random.Generator) -> ShapeBuilder:
    U = rng.uniform
    b = ShapeBuilder("bike", "motorcycle")
    R_r, rr, R_f, rf = U(0.30, 0.33), U(0.06, 0.085), U(0.30, 0.335), U(0.045, 0.058)
    wb = U(1.38, 1.55)
    ha, off = np.radians(U(62, 67)), U(0.03, 0.05)
    L = wb + R_f + R_r + 0.1
    clr = _clearance(L)
    A_r, A_f = _p(0, R_r), _p(wb, R_f)
    h = _p(-np.cos(ha), np.sin(ha))  # steering axis (up, back)
    nf = _p(np.sin(ha), np.cos(ha))  # forward, perpendicular to it

    def Q(s):  # on the steering axis
        return A_f - off * nf + s * h

    def lg(s):  # on the fork legs' line (through the axle, parallel to the axis)
        return A_f + s * h

    # --- layout in the side plane
    z_fl = rf + U(0.05, 0.065)  # fork legs
    s_lc = R_f + U(0.15, 0.22)  # lower and upper triple clamps
    s_uc = s_lc + U(0.14, 0.18)
    PV = _p(U(0.5, 0.58), U(0.3, 0.36))  # swing-arm pivot
    z_sa = rr + 0.045  # swing arm
    HT_bot, HT_top = Q(s_lc + 0.02), Q(s_uc - clr - 0.035)  # the head tube stops clear of the bars
    rail_rear = _p(PV[0] - 0.03, HT_top[1] - U(0.08, 0.14))
    seat_min_y = 2 * R_r + clr + 0.03  # the seat pan stays clear of the rear tyre
    tail = _p(U(-0.08, 0.06), max(rail_rear[1] + U(-0.02, 0.05), seat_min_y - 0.02))
    cradle_bot = U(0.13, 0.17)  # crankcase bottom

    def rail_y(x):  # top rails: from the head down to rail_rear
        return np.interp(x, [rail_rear[0], HT_top[0]], [rail_rear[1], HT_top[1]])

    def sub_y(x):  # subframe under the seat: from rail_rear to the tail
        return np.interp(x, [tail[0], rail_rear[0]], [tail[1], rail_rear[1]])

    # --- engine: crankcase and one or two finned cylinders under the tank
    eng_x0 = PV[0] + 0.02
    lcc, hcc, wcc = U(0.38, 0.48), U(0.22, 0.28), U(0.13, 0.16)

    def front_ok(x1):  # crankcase front and the header ahead of it clear the front tyre
        return min(np.linalg.norm(_p(x1 + 0.08, y) - A_f) for y in (cradle_bot - 0.04, cradle_bot + hcc)) - R_f >= clr + 0.01
    while not front_ok(eng_x0 + lcc) and lcc > 0.26:
        lcc -= 0.01
    eng_x1 = eng_x0 + lcc
    top_y = cradle_bot + hcc
    ep = [_crankcase(eng_x0, eng_x1, cradle_bot, top_y, wcc)]
    vtwin = rng.random() < 0.4
    gammas = [np.radians(U(28, 36)), -np.radians(U(28, 36))] if vtwin else [np.radians(U(8, 28))]
    cyl_half = U(0.065, 0.085) * (0.9 if vtwin else 1.0)
    heads = []
    for k, g in enumerate(gammas):
        ax = _p(np.sin(g), np.cos(g))
        fwd = -_unit(_cross(_Z, ax))  # the cylinder's forward side
        base = _p(eng_x0 + lcc * (0.62 if k == 0 else 0.3), top_y - 0.03)
        hc = U(0.2, 0.3)
        while hc > 0.03:  # the head stays clear of the rails/tank and of the front tyre
            tip = base + (hc + 0.08) * ax
            corners = [tip + sgn * cyl_half * 1.25 * fwd for sgn in (-1, 1)]
            if (max(c_[1] - rail_y(c_[0]) for c_ in corners) <= -0.035 - clr
                    and min(np.linalg.norm(c_ - A_f) for c_ in corners) - R_f >= clr + 0.03):
                break
            hc -= 0.01
        ep.append(_finned_cylinder(base, ax, cyl_half, hc, 4))
        head_c = base + (hc + 0.035) * ax
        ep.append(obox(head_c, [fwd, ax, _Z], [cyl_half * 1.2, 0.04, cyl_half * 1.25]))
        heads.append((head_c, ax, fwd))

    # --- frame: head tube, twin top rails, cradle, subframe, swing arm, pivot, shocks
    fr = Bars(8)
    fr.add(Q(s_lc + 0.008), HT_top, 0.034)
    z_r = U(0.05, 0.07)
    cradle = []
    for sgn in (-1, 1):
        zz = sgn * z_r * _Z
        fr.add(HT_top + sgn * 0.025 * _Z, rail_rear + zz, 0.022)
        fr.add(rail_rear + zz, PV + zz, 0.022)
        fr.add(rail_rear + zz + 0.02 * _X, tail + zz, 0.016)
        fr.add(PV + sgn * (z_sa - 0.01) * _Z, A_r + sgn * z_sa * _Z, 0.024)  # swing arm
        p_front = _p(eng_x1 + 0.035, cradle_bot + 0.45 * hcc) + zz
        cradle.append(polytube(np.array([HT_bot + sgn * 0.02 * _Z, 0.5 * (HT_bot + sgn * 0.02 * _Z + p_front), p_front,
                                         _p(eng_x1 - 0.02, cradle_bot + 0.015) + zz,
                                         _p(eng_x0 + 0.03, cradle_bot + 0.015) + zz, PV + zz]), 0.02, n=8))
    brace = PV + 0.1 * (A_r - PV)
    fr.add(brace - (z_sa - 0.01) * _Z, brace + (z_sa - 0.01) * _Z, 0.02)
    fr.add(PV - (z_sa + 0.01) * _Z, PV + (z_sa + 0.01) * _Z, 0.02)  # pivot spindle
    if rng.random() < 0.6:  # twin rear shocks from the swing arm up to the subframe
        lean = U(0.0, 0.06)
        for sgn in (-1, 1):
            p0 = A_r + 0.22 * (PV - A_r) + sgn * z_sa * _Z
            x1 = p0[0] + lean
            p1 = _p(x1, sub_y(x1), sgn * z_sa)
            fr.add(p0, p1, 0.022)
            fr.add(p1 - sgn * (z_sa - z_r + 0.01) * _Z, p1 + sgn * 0.01 * _Z, 0.012)
    frame = b.add(part(fr.vf(), cradle), "frame")
    engine = b.add(part(ep), "engine", touches=[frame])

    # --- rear wheel; fork (sliders, stanchions, triple clamps, stem, headlight); front wheel
    k_sp = int(rng.choice([3, 5, 6]))
    hub_f, hub_r = z_fl + 0.01, z_sa + 0.012
    b.add(part(_cast_wheel(A_r, R_r, rr, hub_r, k_sp, rng, discs=[(-(hub_r - 0.03), U(0.1, 0.12))],
                           sprocket=(hub_r - 0.03, U(0.09, 0.11)))), "wheel", touches=[frame])
    fb = Bars(10)
    s_sl = U(0.26, 0.32)
    for sgn in (-1, 1):
        zz = sgn * z_fl * _Z
        fb.add(lg(-0.03) + zz, lg(s_sl) + zz, 0.033)
        fb.add(lg(s_sl - 0.06) + zz, lg(s_uc + 0.02) + zz, 0.022)
    fb.add(Q(s_lc - 0.01), Q(s_uc + 0.01), 0.018)
    fv = [fb.vf()]
    for s_ in (s_lc, s_uc):
        fv.append(obox(Q(s_) + 0.5 * off * nf, [nf, h, _Z], [0.5 * off + 0.04, 0.016, z_fl + 0.035]))
    if rng.random() < 0.85:
        lr = U(0.075, 0.095)
        lc = Q(s_lc + 0.04) + (off + 0.1) * nf
        fv.append(loft([circle(lc + x * _X, _Y, _Z, r, n=12) for x, r in
                        ((-0.07, 0.5 * lr), (-0.02, 0.95 * lr), (0.03, lr), (0.035, 0.9 * lr))]))
        fv.append(tube(Q(s_lc + 0.04) + off * nf, lc - 0.05 * _X, 0.015))
    fork = b.add(part(fv), "fork", touches=[frame])
    dual_disc = rng.random() < 0.6
    rd = U(0.13, 0.155)
    discs_f = [(-(hub_f - 0.025), rd)] + ([(hub_f - 0.025, rd)] if dual_disc else [])
    b.add(part(_cast_wheel(A_f, R_f, rf, hub_f, k_sp, rng, discs=discs_f)), "wheel", touches=[fork])

    # --- tank on the top rails (clear of the top clamp), seat from the tank to the tail
    tank_len, tank_h, tank_w = U(0.42, 0.55), U(0.16, 0.22), U(0.13, 0.17)
    tank_x1 = Q(s_uc)[0] - 0.5 * off * np.cos(ha) - 0.04 - clr - 0.01
    tank_x0 = tank_x1 - tank_len
    rings = []
    for t in np.linspace(0, 1, 7):
        x = tank_x0 + t * tank_len
        prof = np.sin(np.pi * (0.12 + 0.8 * t)) ** 0.6
        hh, ww = tank_h * (0.55 + 0.45 * prof), tank_w * (0.6 + 0.4 * prof)
        rings.append(rrect(_p(x, rail_y(x) - 0.015 + 0.5 * hh), _Z, _Y, ww, 0.5 * hh, 0.6 * min(ww, 0.5 * hh), 3))
    tank = b.add(part(loft(rings)), "tank", touches=[frame])
    tank_top = max(r_[:, 1].max() for r_ in rings)
    seat_x1 = tank_x0 + 0.03
    seat_x0 = max(tail[0] + 0.02, seat_x1 - U(0.55, 0.75))
    sw = U(0.11, 0.14)
    rings = []
    for t in np.linspace(0, 1, 6):
        x = seat_x0 + t * (seat_x1 - seat_x0)
        y0 = max(sub_y(x), rail_y(x) if x > rail_rear[0] else 0.0, seat_min_y) - 0.012
        th = U(0.07, 0.1) if t < 0.8 else 0.07
        rings.append(rrect(_p(x, y0 + 0.5 * th), _Z, _Y, sw * (0.8 + 0.2 * np.sin(np.pi * t)), 0.5 * th, 0.03, 3))
    b.add(part(loft(rings)), "seat", touches=[frame, tank])

    # --- handlebar on risers from the top clamp, clear of the tank
    w = U(0.33, 0.42)
    top = Q(s_uc) + 0.5 * off * nf + 0.016 * h
    riser = max(U(0.06, 0.16), tank_top - top[1] + clr + 0.04)
    sweep, rise = U(0.05, 0.18), U(0.0, 0.08)
    zs = np.linspace(-w, w, 11)
    u = np.clip((np.abs(zs) / w - 0.2) / 0.8, 0, 1)
    sm = u * u * (3 - 2 * u)
    bar = np.stack([top[0] - sweep * sm, top[1] + riser + rise * sm, zs], 1)
    hbv = Bars(8)
    for sgn in (-1, 1):
        hbv.add(top + sgn * 0.05 * _Z - 0.01 * _Y, _p(top[0], top[1] + riser, sgn * 0.05), 0.016)
        end, prev = bar[0 if sgn < 0 else -1], bar[1 if sgn < 0 else -2]
        d = _unit(end - prev)
        hbv.add(end - 0.13 * d, end + 0.01 * d, 0.02)
    b.add(part(hbv.vf(), sym_polytube(bar[5:], 0.013, n=8)), "handlebar", touches=[fork])

    # --- exhaust: header from the front cylinder head, down and under the engine, back to a
    # muffler outside the rear wheel's hub; a bracket holds it on the pivot spindle
    head_c, ax, fwd = heads[0]
    z_p = U(0.06, 0.09)
    r_h, r_m = 0.022, U(0.045, 0.065)
    port = head_c + 0.03 * fwd + z_p * _Z
    z_m = max(rr, hub_r) + clr + r_m + 0.012
    m_x0, m_x1 = PV[0] - U(0.0, 0.08), U(-0.08, 0.1)
    m_y0 = U(0.22, 0.3)
    m_y1 = m_y0 + U(0.05, 0.15)
    low_y = cradle_bot - 0.04
    path = np.array([port - 0.02 * fwd, port + 0.05 * fwd, _p(eng_x1 + 0.07, 0.6 * port[1] + 0.4 * low_y, z_p),
                     _p(eng_x1 + 0.02, low_y, z_p + 0.02), _p(0.5 * (eng_x0 + eng_x1), low_y, 0.5 * (z_p + z_m)),
                     _p(eng_x0 - 0.02, 0.5 * (low_y + m_y0), z_m), _p(m_x0 + 0.05, m_y0, z_m)])
    m0, m1 = _p(m_x0, m_y0, z_m), _p(m_x1, m_y1, z_m)
    mdir = _unit(m1 - m0)
    ex = b.add(part(polytube(path, r_h, n=8), tube(m0 - 0.02 * mdir, m1, r_m * 0.85, r_m, n=12),
                    tube(m0 + 0.18 * mdir, PV + (z_sa + 0.005) * _Z, 0.012, n=6)), "exhaust", touches=[engine, frame])
    if rng.random() < 0.4:  # twin exhausts
        b.mirror([ex])

    # --- front mudguard, bracketed sideways to the fork legs
    with_fender = rng.random() < 0.6
    if with_fender:
        Rm = R_f + clr + 0.006
        th_e = np.arctan2(h[1], h[0])
        th0, th1 = th_e - np.radians(U(45, 70)), th_e + np.radians(U(12, 35))
        dt = [(HT_bot, _p(eng_x1 + 0.035, cradle_bot + 0.45 * hcc)), (_p(eng_x1 + 0.035, cradle_bot + 0.45 * hcc),
                                                                      _p(eng_x1 - 0.02, cradle_bot))]
        fits = False
        while th1 > th_e + 0.06 and not fits:  # trim the rear end clear of the cradle, engine and header
            arc = _arc(A_f, Rm + 0.003, th_e, th1, 30)
            d_fr = min(_pts_seg_dist(arc, a_, b_) for a_, b_ in dt) - 0.022 - 0.01
            d_en = np.linalg.norm(arc - _p(eng_x1 + 0.07, cradle_bot + 0.5 * hcc), axis=1).min() - 0.5 * hcc - 0.03
            fits = min(d_fr, d_en) >= clr + 0.006
            th1 -= 0.0 if fits else 0.04
    if with_fender and fits:
        wf = 2 * rf + 0.04
        st = Bars(6)
        for sgn in (-1, 1):
            st.add(A_f + Rm * h + sgn * (0.5 * wf - 0.004) * _Z, A_f + Rm * h + sgn * z_fl * _Z, 0.008)
        b.add(part(_fender(A_f, Rm, th0, th1, wf, 0.005), st.vf()), "fender", touches=[fork])
    return b


# --- tricycle -----------------------------------------------------------------------------------
@register("bike", "tricycle")
def tricycle(rng: np.random.Generator) -> ShapeBuilder:
    """A child's tricycle: big front wheel with pedals on its hub, two small spoked rear wheels
    on an axle. Each rear wheel's spokes are a rotation group about the axle; the rear wheel and
    its spokes are mirrored across z = 0 (a mirrored pair of rotational groups)."""
    U = rng.uniform
    b = ShapeBuilder("bike", "tricycle")
    Rf, rf = U(0.19, 0.25), U(0.025, 0.034)
    Rr, rr = U(0.12, 0.16), U(0.02, 0.028)
    zr = U(0.19, 0.25)  # rear wheel plane
    xf = U(0.5, 0.64)
    tau, off = np.radians(U(10, 22)), U(0.0, 0.025)
    A_f, A_r = _p(xf, Rf), _p(0, Rr)
    L = max(xf + Rf + Rr + 0.02, 2 * (zr + rr) + 0.02)
    clr = _clearance(L)
    h = _p(-np.sin(tau), np.cos(tau))
    nf = _p(np.cos(tau), np.sin(tau))

    def Q(s):
        return A_f - off * nf + s * h

    # --- fork: crown above the tyre, straight blades to the hub, steerer
    r_b, crown_h = 0.012, 0.032
    z_b = rf + 0.02 + r_b
    s_c = np.sqrt((Rf + clr + 0.012 + U(0, 0.02) + crown_h / 2) ** 2 - off ** 2)
    ht_len, r_ht = U(0.08, 0.13), 0.022
    s_hb = s_c + 0.006
    r_stem = 0.014
    s_st = s_hb + ht_len + clr + r_stem + U(0.01, 0.05)
    fb = Bars(8)
    for sgn in (-1, 1):
        fb.add(Q(s_c) + sgn * z_b * _Z, A_f + sgn * z_b * _Z, r_b)
    fb.add(Q(s_c - 0.01), Q(s_st), 0.012)
    fork_vf = [fb.vf(), disc_z(Q(s_c), crown_h / 2, -z_b - 0.012, z_b + 0.012, 10)]

    # --- frame: head tube, arched main tube down to the rear axle, axle with hubs, step plate
    r_mt = U(0.018, 0.024)
    P0 = Q(s_hb + 0.55 * ht_len)
    keep = Rf + clr + r_mt + 0.008  # the main tube stays clear of the front tyre
    phi = np.radians(U(118, 140))
    P_end = _p(0.0, Rr + U(0.05, 0.1))
    rad_mid = keep + U(0.0, 0.05)
    while True:
        P_mid = A_f + rad_mid * _p(np.cos(phi), np.sin(phi))
        main = np.concatenate([_bezier(P0, 0.5 * (P0 + P_mid) + _p(0, 0.03), P_mid, 5),
                               _bezier(P_mid, _p(P_mid[0] - 0.05, P_end[1] + 0.02), P_end, 6)[1:]])
        if np.linalg.norm(main - A_f, axis=1).min() >= keep or rad_mid > 0.6:
            break
        rad_mid += 0.01
    main = np.concatenate([main, [A_r + 0.004 * _Y]])
    k = int(rng.choice([3, 4, 5], p=[0.45, 0.45, 0.1]))
    r_s = 0.0055
    dz = U(0.012, 0.03)  # dished spokes: the hub sits inboard of the rim
    z_hub = zr - dz
    r_hub = max(0.026, (clr + 0.006 + 2 * r_s) / (2 * 0.88 * np.sin(np.pi / k)) + 0.002)
    rim_R = Rr - 2 * rr
    while rim_R - r_hub < 0.05 and k > 3:  # a small wheel takes fewer spokes
        k -= 1
        r_hub = max(0.026, (clr + 0.006 + 2 * r_s) / (2 * 0.88 * np.sin(np.pi / k)) + 0.002)
    fr = Bars(10)
    fr.add(Q(s_hb), Q(s_hb + ht_len), r_ht)
    fr.add(A_r - (zr + 0.02) * _Z, A_r + (zr + 0.02) * _Z, 0.012)
    fv = [polytube(main, r_mt, n=10)]
    for sgn in (-1, 1):
        fv.append(disc_z(A_r, r_hub, sgn * z_hub - 0.022, sgn * z_hub + 0.022, 12))
    if rng.random() < 0.6:  # a step plate behind the axle
        pz = zr - rr - clr - 0.01
        fv.append(box_at(A_r + _p(-U(0.06, 0.09), 0.012), [U(0.14, 0.2), 0.012, 2 * pz]))
    frame = b.add(part(fr.vf(), fv), "frame")
    fork = b.add(part(fork_vf), "fork", touches=[frame])

    # --- front wheel: tyre, plate, hub long enough for the cranks; mirrored pedals on it
    z_arm = z_b + r_b + clr + 0.014
    fw = [torus_z(A_f, Rf - rf, rf, 24, 8), disc_z(A_f, Rf - 1.6 * rf, -0.012, 0.012, 20),
          disc_z(A_f, 0.02, -(z_arm + 0.012), z_arm + 0.012, 10), disc_z(A_f, 0.045, -z_b + 0.004, z_b - 0.004, 14)]
    front = b.add(part(fw), "wheel", touches=[fork])
    alpha = np.radians(U(-60, 60))
    lc = U(0.07, 0.09)
    arm_end = A_f + lc * _p(np.cos(alpha), np.sin(alpha))
    pw = U(0.05, 0.07)
    pedal = b.add(part(tube(A_f + z_arm * _Z, arm_end + z_arm * _Z, 0.01, n=6),
                       tube(arm_end + (z_arm - 0.008) * _Z, arm_end + (z_arm + 0.02) * _Z, 0.007, n=6),
                       box_at(arm_end + (z_arm + 0.016 + pw / 2) * _Z, [0.075, 0.022, pw])), "pedal", touches=[front])
    b.mirror([pedal])

    # --- handlebar and seat
    a_s, l_s = np.radians(U(20, 60)), U(0.03, 0.07)
    top = Q(s_st - 0.012)
    C = top + l_s * _p(np.cos(a_s), np.sin(a_s))
    w, sweep, rise = U(0.17, 0.24), U(0.04, 0.11), U(0.03, 0.1)
    zs = np.linspace(-w, w, 11)
    u = np.clip((np.abs(zs) / w - 0.25) / 0.75, 0, 1)
    sm = u * u * (3 - 2 * u)
    bar = np.stack([C[0] - sweep * sm, C[1] + rise * sm, zs], 1)
    hb_ = Bars(8)
    hb_.add(top, C, r_stem)
    for end, prev in ((bar[0], bar[1]), (bar[-1], bar[-2])):
        d = _unit(end - prev)
        hb_.add(end - 0.09 * d, end + 0.01 * d, 0.017)
    b.add(part(hb_.vf(), sym_polytube(bar[5:], 0.011, n=8)), "handlebar", touches=[fork])
    # seat post from the main tube's low run, up to a wide saddle (maybe with a backrest)
    i_s = int(np.argmin(np.abs(main[:, 0] - U(0.12, 0.22))))
    ps = main[i_s]
    sl, sw, sh = U(0.17, 0.21), U(0.15, 0.19), U(0.05, 0.07)
    y_s = max(U(0.36, 0.46), ps[1] + 0.08)
    y_s = max(y_s, 2 * Rr + clr + 0.02) if sw / 2 > zr - rr - clr - 0.01 else y_s
    cen = _p(ps[0] - 0.015, y_s)
    sv = [tube(ps - 0.01 * _Y, cen + 0.01 * _Y, 0.013, n=8), saddle(cen, sl, sw, 0.6 * sw, sh)]
    if rng.random() < 0.4:
        sv.append(obox(cen + _p(-0.5 * sl + 0.01, 0.09 + sh * 0.5), [_unit(_p(-0.25, 1)), _unit(_p(1, 0.25)), _Z],
                       [0.07, 0.01, 0.4 * sw]))
    b.add(part(sv), "seat", touches=[frame])

    # --- rear wheels: tyre with an inboard rim ring (chiral, so its mirror is no translate);
    # k dished spokes from the hub to the rim, rotated about the axle; then wheel + spokes mirrored
    wheel = b.add(part(torus_z(A_r + zr * _Z, Rr - rr, rr, 24, 8),
                       torus_z(A_r + zr * _Z, rim_R - 0.002, 0.008, 24, 4, z_offset=-0.006)), "wheel")
    a0 = U(0, 2 * np.pi)
    lead = U(0.15, 0.35)  # spokes leave the hub ahead of where they meet the rim (no mirror plane)
    p0 = A_r + _p(0.88 * r_hub * np.cos(a0 + lead), 0.88 * r_hub * np.sin(a0 + lead), z_hub)
    p1 = A_r + _p((rim_R + 0.004) * np.cos(a0), (rim_R + 0.004) * np.sin(a0), zr)
    spoke = b.add(part(tube(p0, p1, r_s, n=8)), "spoke", touches=[wheel, frame])
    members = b.rotate([spoke], k, axis=(0.0, 0.0, 1.0), point=A_r + zr * _Z)
    b.mirror([wheel] + [m[0] for m in members])
    return b
