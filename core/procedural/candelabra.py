"""Candelabra: with-arms, without-arms, two-level.

Frame: +y up, the stem on the y axis (x = z = 0), standing on y = 0; the left–right mirror plane
is z = 0. Turned parts (base, stem, drip pans, candles in their cups) are solids of revolution
about their own vertical axis; arms are round bars bent along S- or U-curves.

Labels: base, stem, arm, candle, drip_pan, finial. A ``candle`` part is a candle standing in its
cup (the cup's socket and rim with the candle set into it).

* with-arms: base, stem, k = 2–4 arms around the stem, each with a candle — the arm and candle
  rotated together about the stem (one rotation group, two orbits of k; for k = 2 a mirror pair
  across z = 0 instead, as the conventions report congruent pairs as reflections) — and on top
  a central candle, a finial or nothing. 6–11 parts.
* without-arms: a single candlestick (base, stem, optional drip pan, candle) or a row of 3–5
  candles (a translational row) on a horizontal bar (label arm) held by one central stem or by
  two mirrored feet. 3–8 parts.
* two-level: base, stem, a lower ring of k1 = 2–3 arms with their candles, an upper level that
  is either a pair of arms with candles or a ring of k2 = 3–4 candles standing on a disc turned
  on the stem (each ring a rotation group about the stem or a mirror pair), and a top candle, a
  finial or nothing. 9–13 parts.

About 8.4 parts on average (with-arms 8.4, without-arms 5, two-level 11.8).

Cups, candles and arms of different rings differ in size, so no two rings are congruent.
"""
from __future__ import annotations

import numpy as np

from . import register
from .base import ShapeBuilder
from .meshkit import cross as _cross, join as _join, part as _part

X, Y, Z = np.eye(3)
LABELS = ("base", "stem", "arm", "candle", "drip_pan", "finial")


# --- fast closed meshes: pieces are (vertices, faces) pairs, outward wound ----------------------
_TOPO: dict = {}



def _topo(s_n, m):
    f = _TOPO.get((s_n, m))
    if f is None:
        k = np.arange(m)
        k1 = np.roll(k, -1)
        s = np.arange(s_n - 1)[:, None]
        a, b, c, d = s * m + k, s * m + k1, (s + 1) * m + k, (s + 1) * m + k1
        i0, e = s_n * m, (s_n - 1) * m
        f = _TOPO[(s_n, m)] = np.concatenate([np.stack([a, b, d], -1).reshape(-1, 3), np.stack([a, d, c], -1).reshape(-1, 3),
                                              np.stack([np.full(m, i0), k1, k], -1), np.stack([np.full(m, i0 + 1), e + k, e + k1], -1)])
    return f


def _loft(rings, caps=None):
    """Closed piece through rings (S, M, 3), the ends fanned to their centroids (or ``caps``)."""
    r = np.asarray(rings, float)
    v = np.vstack([r.reshape(-1, 3), caps if caps is not None else (r[0].mean(0), r[-1].mean(0))])
    f = _topo(*r.shape[:2])
    t = v[f]
    vol = np.einsum("ij,ij->", t[:, 0], _cross(t[:, 1], t[:, 2]))
    return v, (f if vol >= 0 else f[:, ::-1])




def _revolve(profile, n=16, at=(0.0, 0.0, 0.0)):
    """Solid of revolution about the vertical line through ``at``; profile [(r, y), …] from the
    axis (r = 0) round to the axis. Keep n a multiple of 4: the section is then as wide across x
    as across z, so fitted boxes of turned parts do not depend on how the polygon happens to lie."""
    p = np.asarray(profile, float)
    phi = 2 * np.pi * (np.arange(n) + 0.5) / n
    inner = p[1:-1]
    at = np.asarray(at, float)
    rings = np.stack([inner[:, :1] * np.cos(phi), np.repeat(inner[:, 1:], n, 1), inner[:, :1] * np.sin(phi)], -1) + at
    return _loft(rings, caps=(at + [0, p[0, 1], 0], at + [0, p[-1, 1], 0]))


def _tube(path, radius, n=8, normal=Z):
    """Round bar along a polyline (N, 3); radius per point or scalar."""
    path = np.asarray(path, float)
    t = np.gradient(path, axis=0)
    t /= np.sqrt((t * t).sum(1))[:, None]
    w = normal - (t @ normal)[:, None] * t
    w /= np.sqrt((w * w).sum(1))[:, None]
    u = _cross(t, w)
    r = np.broadcast_to(np.asarray(radius, float), (len(path),))[:, None, None]
    phi = 2 * np.pi * np.arange(n) / n
    rings = path[:, None] + r * (np.cos(phi)[None, :, None] * w[:, None] + np.sin(phi)[None, :, None] * u[:, None])
    return _loft(rings)


def _bezier3(p0, p1, p2, p3, n):
    t = np.linspace(0.0, 1.0, n)[:, None]
    return (1 - t) ** 3 * p0 + 3 * t * (1 - t) ** 2 * p1 + 3 * t ** 2 * (1 - t) * p2 + t ** 3 * p3


# --- turned parts ----------------------------------------------------------------------------------
def _base_profile(rng, rb, hb, r_top):
    """A turned foot: flat bottom of radius rb, an ogee or stepped dome up to r_top at height hb."""
    if rng.random() < 0.5:  # ogee
        k = rng.uniform(0.75, 0.9)
        return [(0, 0), (rb, 0), (rb, 0.18 * hb), (k * rb, 0.35 * hb), (0.5 * (k * rb + r_top), 0.55 * hb),
                (1.5 * r_top, 0.8 * hb), (r_top, hb), (0, hb)]
    s1 = rng.uniform(0.6, 0.75)
    return [(0, 0), (rb, 0), (rb, 0.3 * hb), (s1 * rb, 0.4 * hb), (s1 * rb, 0.65 * hb), (0.45 * s1 * rb + r_top, 0.75 * hb),
            (r_top, hb), (0, hb)]


def _stem_profile(rng, y0, y1, rs, collars=(), n_knops=1):
    """A turned stem from y0 to y1 (radius rs, slightly tapered) with ``n_knops`` bulging knops
    in the longest free stretches and, at each collar (y, radius, half height), a disc the arms
    grow out of."""
    h = y1 - y0
    feats = [(y, r, hh, "collar") for y, r, hh in collars]
    stops = [y0 + 0.06 * h]
    for y, r, hh in sorted(collars):
        stops += [y - 1.3 * hh, y + 1.3 * hh]
    stops.append(y1 - 0.04 * h)
    free = sorted(zip(stops[::2], stops[1::2]), key=lambda ab: ab[0] - ab[1])  # longest first
    for lo, hi in free[:n_knops]:
        lo, hi = lo + 0.02 * h, hi - 0.02 * h
        if hi - lo > 0.06 * h:
            hk = min(0.3 * (hi - lo), rng.uniform(0.03, 0.06) * h + 0.01)
            c = rng.uniform(lo + hk, hi - hk)
            feats.append((c, rs * rng.uniform(1.7, 2.4), hk, "knop"))
    pts = [(0.0, y0), (1.3 * rs, y0), (rs, y0 + 0.03 * h)]
    for y, r, hh, kind in sorted(feats):
        rr = rs * (1 - 0.15 * (y - y0) / h)
        if kind == "collar":
            pts += [(rr, y - 1.3 * hh), (r, y - hh), (r, y + hh), (rr, y + 1.3 * hh)]
        else:
            pts += [(rr, y - hh), (0.6 * r + 0.4 * rr, y - 0.65 * hh), (r, y - 0.15 * hh), (r, y + 0.15 * hh),
                    (0.6 * r + 0.4 * rr, y + 0.65 * hh), (rr, y + hh)]
    rt = rs * 0.85
    return pts + [(rt, y1 - 0.02 * h), (1.15 * rt, y1), (0.0, y1)]


def _cup_profile(rc, hc, flare):
    """Candle cup (socket with a drip-pan rim) from y = 0 to hc, solid, top flat."""
    return [(0, 0), (0.4 * rc, 0), (0.35 * rc, 0.18 * hc), (0.8 * rc, 0.45 * hc), (rc, 0.72 * hc), (0.9 * rc, 0.84 * hc),
            (flare * rc, 0.92 * hc), (flare * rc, hc), (0, hc)]


def _candle_profile(rd, hd):
    return [(0, 0), (rd, 0), (rd, hd), (0.6 * rd, hd + 0.12 * rd), (0.12 * rd, hd + 0.2 * rd), (0.1 * rd, hd + 0.75 * rd),
            (0, hd + 0.85 * rd)]


def _holder(b: ShapeBuilder, rng, at, rc, hc, rd, hd, below, ins):
    """A candle in its cup, one part (label candle): the cup's bottom at ``at`` (3,), the candle
    set ``ins`` deep into it; it touches ``below``. Returns (part, top of the candle)."""
    base = np.asarray(at) + [0, hc - ins, 0]
    part = b.add(_part(_revolve(_cup_profile(rc, hc, rng.uniform(1.15, 1.4)), 16, at),
                       _revolve(_candle_profile(rd, hd), 12, base)), "candle", touches=below)
    return part, base[1] + hd + 0.85 * rd


def _finial(rng, y0, rs):
    h = rng.uniform(0.06, 0.12)
    r = rs * rng.uniform(1.3, 2.0)
    return _revolve([(0, y0), (0.8 * rs, y0), (r, y0 + 0.35 * h), (0.6 * r, y0 + 0.6 * h), (0.2 * r, y0 + 0.8 * h),
                     (0.05 * r, y0 + h), (0, y0 + 1.05 * h)], 12)


# --- arms ------------------------------------------------------------------------------------------
def _arm_path(rng, r0, ya, reach, y_end, swirl, n=11):
    """Centre line of arm 0 (in the plane z = 0 towards +x, unless swirled): leaves the collar
    at (r0, ya) sideways, sags or rises, and enters its cup vertically from below at
    (reach, y_end)."""
    sag = rng.uniform(-0.06, 0.12)
    v = rng.uniform(0.05, 0.12)
    pts = _bezier3(np.array([r0, ya]), np.array([r0 + rng.uniform(0.3, 0.6) * (reach - r0), ya - sag]),
                   np.array([reach, y_end - v - max(0.0, sag) * 0.3]), np.array([reach, y_end]), n)
    ang = swirl * np.sin(np.pi * np.linspace(0.0, 1.0, n))
    return np.stack([pts[:, 0] * np.cos(ang), pts[:, 1], pts[:, 0] * np.sin(ang)], 1)


def _ring(b: ShapeBuilder, rng, stem, k, path, phase, r_arm, rc, hc, rd, hd):
    """k arms about the stem with a candle (in its cup) each: arm 0 along ``path`` (built towards
    +x, turned by ``phase`` about the stem; it ends 0.012 inside its cup's bottom), then copied
    with its candle — rotated about the stem (one rotation group, two orbits of k), or for k = 2
    mirrored across the vertical plane through the stem across the arm (a planar arm)."""
    path = _phased(path, phase)
    radius = r_arm * np.linspace(1.15, 0.85, len(path))
    across = np.array([np.sin(phase), 0.0, np.cos(phase)])  # normal of the arm's plane
    arm = b.add(_part(_tube(path, radius, 8, normal=across)), "arm", touches=[stem])
    candle, top = _holder(b, rng, path[-1] - [0, 0.012, 0], rc, hc, rd, hd, [arm], 0.022)
    if k == 2:
        b.mirror([arm, candle], normal=(np.cos(phase), 0.0, -np.sin(phase)))
    else:
        b.rotate([arm, candle], k, axis=Y, point=(0.0, 0.0, 0.0))
    return top


def _phased(path, phase):
    c, s = np.cos(phase), np.sin(phase)
    return np.stack([c * path[:, 0] + s * path[:, 2], path[:, 1], -s * path[:, 0] + c * path[:, 2]], 1)


def _clear_above(path, r_arm, radius, gap):
    """Lowest y that stays ``gap`` above the arm ``path`` within ``radius`` of the axis."""
    near = np.hypot(path[:, 0], path[:, 2]) < radius + r_arm * 1.2 + gap
    return float(path[near, 1].max() + 1.2 * r_arm + gap) if near.any() else -np.inf


def _hub_radius(k, r_arm, rs, gap):
    """Collar radius that keeps neighbouring arm roots ``gap`` apart."""
    return max(1.8 * rs, 2.2 * r_arm, (1.4 * gap + 2.3 * r_arm) / (2 * np.sin(np.pi / k)))


def _min_reach(k, rc, gap):
    """Arm reach that keeps neighbouring cups (rims up to 1.4 rc) ``gap`` apart."""
    return (2.8 * rc + 1.5 * gap) / (2 * np.sin(np.pi / k))


def _top(b: ShapeBuilder, rng, stem, y_top, rs, rc, hc, rd, hd, kind):
    if kind == "candle":
        return _holder(b, rng, (0.0, y_top - 0.012, 0.0), rc, hc, rd, hd, [stem], 0.022)[1]
    if kind == "finial":
        m = _finial(rng, y_top - 0.01, rs)
        b.add(_part(m), "finial", touches=[stem])
        return float(m[0][:, 1].max())
    return y_top


# --- sub-classes -----------------------------------------------------------------------------------
#: Build-unit clearance between parts that do not touch: the shapes are at most about 1.5 long
#: before normalising to 1.4, so this stays above check.GAP (0.03) afterwards.
GAP = 0.036


@register("candelabra", "with-arms")
def with_arms(rng) -> ShapeBuilder:
    b = ShapeBuilder("candelabra", "with-arms")
    k = int(rng.choice([2, 3, 4], p=[0.4, 0.4, 0.2]))
    rs = rng.uniform(0.022, 0.035)
    r_arm, rc, hc = rng.uniform(0.011, 0.017), rng.uniform(0.032, 0.045), rng.uniform(0.075, 0.1)
    rd, hd = rc * rng.uniform(0.6, 0.75), rng.uniform(0.14, 0.3)
    reach = max(rng.uniform(0.22, 0.38), _min_reach(k, rc, GAP))
    rb, hb = rng.uniform(0.12, 0.2), rng.uniform(0.05, 0.09)
    ya = rng.uniform(0.38, 0.6)
    r_hub = _hub_radius(k, r_arm, rs, GAP)
    hh = max(1.6 * r_arm, 0.02)
    swirl = rng.uniform(0.2, 0.4) * rng.choice([-1, 1]) if rng.random() < 0.35 and k > 2 else 0.0
    path = _arm_path(rng, r_hub - 0.01, ya, reach, ya + rng.uniform(0.0, 0.2), swirl)
    top_kind = str(rng.choice(["candle", "finial", "none"], p=[0.5, 0.3, 0.2]))
    rc_top = rc * rng.uniform(1.15, 1.3)
    y_top = max(ya + hh + rng.uniform(0.06, 0.3), _clear_above(path, 1.15 * r_arm, 1.4 * rc_top, GAP) + 0.012)
    base = b.add(_part(_revolve(_base_profile(rng, rb, hb, 1.3 * rs), 16)), "base")
    stem = b.add(_part(_revolve(_stem_profile(rng, hb - 0.01, y_top, rs, [(ya, r_hub, hh)], int(rng.integers(1, 3))), 16)),
                 "stem", touches=[base])
    _ring(b, rng, stem, k, path, -np.pi / 2 if k == 2 else 0.0, r_arm, rc, hc, rd, hd)  # a pair spreads left–right
    _top(b, rng, stem, y_top, rs, rc_top, hc * rng.uniform(1.1, 1.25), rd * rng.uniform(1.15, 1.3),
         hd * rng.uniform(1.15, 1.4), top_kind)
    return b


@register("candelabra", "two-level")
def two_level(rng) -> ShapeBuilder:
    b = ShapeBuilder("candelabra", "two-level")
    k1 = int(rng.choice([2, 3], p=[0.55, 0.45]))
    on_disc = rng.random() < 0.5  # the upper ring: candles standing on a disc, or a pair of arms
    k2 = int(rng.choice([3, 4], p=[0.6, 0.4])) if on_disc else 2
    rs = rng.uniform(0.022, 0.032)
    rb, hb = rng.uniform(0.13, 0.2), rng.uniform(0.05, 0.09)
    # lower ring: the wider one
    ra1, rc1, hc1 = rng.uniform(0.012, 0.017), rng.uniform(0.035, 0.045), rng.uniform(0.08, 0.1)
    rd1, hd1 = rc1 * rng.uniform(0.6, 0.72), rng.uniform(0.14, 0.24)
    # upper ring: smaller cups, shorter candles, thinner arms
    ra2, rc2, hc2 = ra1 * rng.uniform(0.75, 0.9), rc1 * rng.uniform(0.75, 0.88), hc1 * rng.uniform(0.85, 0.95)
    rd2, hd2 = rc2 * rng.uniform(0.6, 0.72), hd1 * rng.uniform(0.7, 0.85)
    top_kind = str(rng.choice(["candle", "finial", "none"], p=[0.6, 0.3, 0.1]))
    rc_top = rc1 * rng.uniform(1.12, 1.25)
    if on_disc:  # the candles' radius on the disc keeps them clear of one another and of the top one
        reach2 = max(rng.uniform(0.08, 0.14), _min_reach(k2, rc2, GAP), 1.4 * (rc2 + rc_top) + 1.5 * GAP)
        r_disc = reach2 + rng.uniform(1.0, 1.5) * rc2
        hh_d = rng.uniform(0.006, 0.01)
        outer2 = r_disc  # how far the upper level reaches out
    else:
        reach2 = max(rng.uniform(0.14, 0.22), _min_reach(k2, rc2, GAP))
        outer2 = reach2 + 1.4 * rc2
    reach1 = max(outer2 + 1.4 * rc1 + rng.uniform(1.5, 3.0) * GAP + rng.uniform(0.0, 0.1), _min_reach(k1, rc1, GAP))
    ya1 = rng.uniform(0.3, 0.45)
    hub1 = _hub_radius(k1, ra1, rs, GAP)
    hh1 = max(1.6 * ra1, 0.02)
    swirl = rng.uniform(0.2, 0.35) * rng.choice([-1, 1]) if rng.random() < 0.3 and k1 > 2 else 0.0
    p1 = _arm_path(rng, hub1 - 0.01, ya1, reach1, ya1 + rng.uniform(0.0, 0.15), swirl)
    phase1 = -np.pi / 2 if k1 == 2 else 0.0
    phase2 = phase1 + np.pi / max(k1, k2)  # the upper candles between the lower ones
    clear1 = _clear_above(p1, 1.15 * ra1, outer2, GAP)  # the upper level stays above the lower arms
    if on_disc:
        ya2 = max(ya1 + rng.uniform(0.14, 0.28), clear1 + 1.3 * hh_d, ya1 + hh1 + 1.3 * hh_d + 0.03)
        collar2 = (ya2, r_disc, hh_d)
        y_top = ya2 + 1.3 * hh_d + rng.uniform(0.06, 0.2)
    else:
        hub2, hh2 = _hub_radius(k2, ra2, rs, GAP), max(1.6 * ra2, 0.018)
        rel = _arm_path(rng, hub2 - 0.01, 0.0, reach2, rng.uniform(0.0, 0.12), 0.0)
        ya2 = max(ya1 + rng.uniform(0.12, 0.25), clear1 - (rel[:, 1].min() - 1.2 * ra2 - 0.012), ya1 + hh1 + hh2 + 0.02)
        p2 = rel + [0.0, ya2, 0.0]
        collar2 = (ya2, hub2, hh2)
        y_top = max(ya2 + hh2 + rng.uniform(0.05, 0.2), _clear_above(p2, 1.15 * ra2, 1.4 * rc_top, GAP) + 0.012)
    base = b.add(_part(_revolve(_base_profile(rng, rb, hb, 1.3 * rs), 16)), "base")
    stem = b.add(_part(_revolve(_stem_profile(rng, hb - 0.01, y_top, rs, [(ya1, hub1, hh1), collar2],
                                              int(rng.integers(1, 3))), 16)), "stem", touches=[base])
    _ring(b, rng, stem, k1, p1, phase1, ra1, rc1, hc1, rd1, hd1)
    if on_disc:  # candles standing on the disc (the stem's upper collar), rotated about the stem
        at = reach2 * np.array([np.cos(phase2), 0.0, -np.sin(phase2)]) + [0.0, ya2 + hh_d - 0.004, 0.0]
        candle, _ = _holder(b, rng, at, rc2, hc2, rd2, hd2, [stem], 0.022)
        b.rotate([candle], k2, axis=Y, point=(0.0, 0.0, 0.0))
    else:
        _ring(b, rng, stem, k2, p2, phase2, ra2, rc2, hc2, rd2, hd2)
    _top(b, rng, stem, y_top, rs, rc_top, hc1 * rng.uniform(1.1, 1.2), rc_top * rng.uniform(0.62, 0.72),
         hd1 * rng.uniform(1.2, 1.45), top_kind)
    return b


@register("candelabra", "without-arms")
def without_arms(rng) -> ShapeBuilder:
    b = ShapeBuilder("candelabra", "without-arms")
    rs = rng.uniform(0.02, 0.032)
    rc, hc = rng.uniform(0.03, 0.042), rng.uniform(0.075, 0.1)
    rd = rc * rng.uniform(0.6, 0.75)
    if rng.random() < 0.5:  # a single candlestick
        rb, hb = rng.uniform(0.1, 0.17), rng.uniform(0.04, 0.08)
        y_top = rng.uniform(0.35, 0.65)
        base = b.add(_part(_revolve(_base_profile(rng, rb, hb, 1.3 * rs), 16)), "base")
        below = []
        if rng.random() < 0.8:  # drip pan under the cup; the stem runs through it into the cup
            rdp, t = rng.uniform(0.065, 0.11), rng.uniform(0.012, 0.02)
            pan = b.add(_part(_revolve([(0, y_top), (0.9 * rdp, y_top), (rdp, y_top + 1.8 * t), (0.93 * rdp, y_top + 1.8 * t),
                                        (0.82 * rdp, y_top + t), (0, y_top + t)], 16)), "drip_pan")
            below.append(pan)
            y_top += t
        stem = b.add(_part(_revolve(_stem_profile(rng, hb - 0.01, y_top - 0.004, rs, (), int(rng.integers(1, 4))), 16)),
                     "stem", touches=[base, *below])
        _holder(b, rng, (0.0, y_top - 0.012, 0.0), rc, hc, rd, rng.uniform(0.22, 0.45), [stem, *below], 0.022)
        return b
    # a row of holders on a bar
    n = int(rng.choice([3, 4, 5], p=[0.5, 0.3, 0.2]))
    central = n % 2 == 0 and rng.random() < 0.6
    r_post = rs if central else rs * rng.uniform(0.8, 1.0)
    step = max(rng.uniform(0.13, 0.2), 2 * (1.3 * r_post + 1.4 * rc + GAP))
    r_bar = rng.uniform(0.014, 0.022)
    y_bar = rng.uniform(0.28, 0.48)
    half = (n - 1) * step / 2 + rng.uniform(0.04, 0.08)
    zs = np.linspace(-half, half, 7)
    knob = 1.5 * r_bar  # turned knobs on the bar's ends
    ball = [(0, y_bar - knob), (knob, y_bar - 0.6 * knob), (knob, y_bar + 0.6 * knob), (0, y_bar + knob)]
    knobs = [_revolve(ball, 8, (0.0, 0.0, sz * (half + 0.6 * knob))) for sz in (-1, 1)]
    bar = b.add(_part(_tube(np.stack([np.zeros(7), np.full(7, y_bar), zs], 1), r_bar, 10, normal=X), *knobs), "arm")
    if central:
        rb, hb = rng.uniform(0.12, 0.18), rng.uniform(0.04, 0.08)
        base = b.add(_part(_revolve(_base_profile(rng, rb, hb, 1.3 * rs), 16)), "base")
        b.add(_part(_revolve(_stem_profile(rng, hb - 0.01, y_bar, rs, (), int(rng.integers(1, 3))), 16)), "stem",
              touches=[base, bar])
    else:  # two feet, each a turned foot with a post, at a gap between the holders; mirrored
        zf = step * ((n - 1) / 2 - 0.5)
        rb, hb = min(rng.uniform(0.07, 0.11), zf - 0.7 * GAP), rng.uniform(0.035, 0.06)
        foot = _join([_revolve(_base_profile(rng, rb, hb, 1.3 * r_post), 16, (0, 0, zf)),
                      _revolve(_stem_profile(rng, hb - 0.01, y_bar, r_post, (), 1), 12, (0, 0, zf))])
        f0 = b.add(_part(foot), "base", touches=[bar])
        b.mirror([f0], normal=Z)
    candle, _ = _holder(b, rng, (0.0, y_bar + r_bar - 0.01, -(n - 1) * step / 2), rc, hc, rd, rng.uniform(0.14, 0.3),
                        [bar], 0.022)
    b.translate([candle], n, step=(0.0, 0.0, step))  # (its mirror pairs are implied by the row)
    return b
