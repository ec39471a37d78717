"""Chairs: armchair, folding, swivel, four-leg, sofa (about 12 parts on average).

Frame: +y up, +x forward (the sitter faces +x), z lateral; the seat top is at y = ``h``. The
left–right mirror plane is z = 0. Labels: seat, back, leg, arm, base, column, wheel, slat,
rail, cushion, stretcher.
"""
from __future__ import annotations

import numpy as np

from . import primitives as P
from . import register
from .base import ShapeBuilder

X, Y, Z = np.eye(3)


def _seat(b: ShapeBuilder, rng, width, depth, h, thick, cushion: bool):
    if cushion:
        m = P.place(P.rounded_box([depth, thick, width], radius=0.35 * thick), None, [0, h - thick / 2, 0])
    else:
        m = P.place(P.box([depth, thick, width]), None, [0, h - thick / 2, 0])
    return b.add(m, "seat")


def _legs(b: ShapeBuilder, rng, seat, width, depth, h, thick, round_legs: bool, splay: float):
    """Four legs under the seat corners (front-left built, mirrored front–back, then left–right)."""
    r0 = rng.uniform(0.018, 0.03)
    r1 = r0 * rng.uniform(0.55, 0.9)  # tapered towards the floor
    inset = r0 + rng.uniform(0.01, 0.04)
    top = np.array([depth / 2 - inset, h - thick + 0.008, width / 2 - inset])
    foot = top + np.array([splay, -(h - thick + 0.01), splay])
    if round_legs:
        leg = P.frustum_between(top + [0, 0.005, 0], foot, r0, r1, 12)
    else:
        leg = P.hull(np.concatenate([P.box([2 * r0, 0.001, 2 * r0]).vertices + top + [0, 0.005, 0],
                                     P.box([2 * r1, 0.001, 2 * r1]).vertices + foot]))
    fl = b.add(leg, "leg", touches=[seat])
    (bl,) = b.mirror([fl], normal=X, point=[0, 0, 0])
    b.mirror([fl, bl], normal=Z)
    return fl, bl, top, foot, r0


def _slatted_back(b: ShapeBuilder, rng, seat, width, depth, h, back_h, lean):
    """Two mirrored posts, a top rail and 2–5 vertical slats in a translational row."""
    post_w = rng.uniform(0.03, 0.045)
    x0 = -depth / 2 + post_w / 2 + 0.005
    base = np.array([x0, h - 0.005, width / 2 - post_w / 2 - 0.005])
    tip = base + np.array([-lean, back_h, 0])
    post = b.add(P.sweep_rect(np.linspace(base, tip, 4), post_w, post_w), "back", touches=[seat])
    rail_h = rng.uniform(0.07, 0.14)
    zr = width / 2 - post_w - 0.004
    rail_c0 = np.array([x0 - lean * (back_h - rail_h / 2) / back_h, h + back_h - rail_h / 2 - 0.01, 0])
    rail = b.add(P.place(P.box([0.025, rail_h, 2 * zr + 0.01]), _lean_rot(lean, back_h), rail_c0), "rail", touches=[post])
    (post_r,) = b.mirror([post], normal=Z, external={})
    b.touch(rail, post_r)
    n = int(rng.integers(2, 6))
    span = 2 * zr
    slat_w = min(rng.uniform(0.03, 0.06), 0.6 * span / n - 0.035)
    gap = (span - n * slat_w) / (n + 1)
    if gap < 0.035:
        n, slat_w = 2, 0.04
        gap = (span - n * slat_w) / (n + 1)
    slat_len = back_h - rail_h + 0.01
    z_first = -zr + gap + slat_w / 2
    c = np.array([x0 - lean * (slat_len / 2) / back_h, h + slat_len / 2 - 0.012, z_first])
    slat = b.add(P.place(P.box([0.018, slat_len, slat_w]), _lean_rot(lean, back_h), c), "slat", touches=[seat, rail])
    b.translate([slat], n, step=[0, 0, slat_w + gap])
    return post, post_r


def _lean_rot(lean, height):
    return P.rot(Z, np.arctan2(lean, height))


def _panel_back(b: ShapeBuilder, rng, seat, width, depth, h, back_h, lean, label="back", curved=True):
    """A solid back panel standing in the seat's rear edge, curved around the sitter, leaning back."""
    t = rng.uniform(0.025, 0.05)
    bend = rng.uniform(0.02, 0.08) if curved else 0.0
    zs = np.linspace(-width / 2 + 0.01, width / 2 - 0.01, 7)
    path = np.stack([bend * (2 * zs / width) ** 2, np.zeros_like(zs), zs], 1)
    slab = P.sweep_rect(path, back_h, t, normal=Y)
    theta = np.arctan2(lean, back_h)
    x0 = -depth / 2 + t / 2 + 0.01 - np.sin(theta) * back_h / 2
    y0 = h - 0.005 + np.cos(theta) * back_h / 2 + np.sin(theta) * t / 2
    return b.add(P.place(slab, P.rot(Z, theta), [x0, y0, 0]), label, touches=[seat])


@register("chair", "four-leg")
def four_leg(rng) -> ShapeBuilder:
    b = ShapeBuilder("chair", "four-leg")
    width = rng.uniform(0.42, 0.55)
    depth = width * rng.choice([rng.uniform(0.72, 0.86), rng.uniform(1.15, 1.3)])
    h = rng.uniform(0.42, 0.5)
    thick = rng.uniform(0.05, 0.07)
    seat = _seat(b, rng, width, depth, h, thick, cushion=bool(rng.random() < 0.4))
    fl, bl, top, foot, r0 = _legs(b, rng, seat, width, depth, h, thick, bool(rng.random() < 0.6), rng.uniform(0, 0.04))
    back_h = rng.uniform(0.4, 0.55)
    lean = rng.uniform(0.0, 0.08)
    if rng.random() < 0.6:
        _slatted_back(b, rng, seat, width, depth, h, back_h, lean)
    else:
        _panel_back(b, rng, seat, width, depth, h, back_h, lean, curved=bool(rng.random() < 0.6))
    if rng.random() < 0.5:
        _stretchers(b, rng, fl, bl, top, foot, r0)
    if rng.random() < 0.5:  # aprons under the seat's front and back edges
        ah = rng.uniform(0.05, 0.08)
        apron = b.add(P.place(P.box([0.02, ah, 2 * (top[2] - r0) + 0.01]), None,
                              [top[0] + 0.3 * r0, h - thick - ah / 2 + 0.006, 0]),
                      "rail", touches=[seat, fl, fl + 2])
        b.mirror([apron], normal=X, external={fl: bl, fl + 2: fl + 3})
    return b


def _stretchers(b: ShapeBuilder, rng, fl, bl, top, foot, r0):
    """Side stretchers between the front and back legs, mirrored left–right."""
    y = rng.uniform(0.12, 0.22)
    frac = (top[1] - y) / (top[1] - foot[1])
    p_front = top + frac * (foot - top)
    p_back = p_front * np.array([-1, 1, 1])
    s = b.add(P.rod(p_front + [0.01, 0, 0], p_back - [0.01, 0, 0], r0 * 0.45, 8), "stretcher", touches=[fl, bl])
    b.mirror([s], normal=Z, external={fl: fl + 2, bl: bl + 2})


@register("chair", "armchair")
def armchair(rng) -> ShapeBuilder:
    b = ShapeBuilder("chair", "armchair")
    width = rng.uniform(0.55, 0.7)
    depth = width * rng.uniform(0.78, 0.9)
    h = rng.uniform(0.4, 0.47)
    thick = rng.uniform(0.05, 0.09)
    seat = _seat(b, rng, width, depth, h, thick, cushion=True)
    fl, bl, top, foot, r0 = _legs(b, rng, seat, width, depth, h, thick, bool(rng.random() < 0.5), rng.uniform(0, 0.03))
    back_h = rng.uniform(0.45, 0.6)
    _panel_back(b, rng, seat, width, depth, h, back_h, rng.uniform(0.03, 0.1), curved=False)
    # arm: a support post on the seat's side and a rest bar towards the front
    arm_h = rng.uniform(0.2, 0.28)
    zc = width / 2 - 0.03
    post_x = depth / 2 - rng.uniform(0.05, 0.1)
    post = b.add(P.rod([post_x, h - 0.01, zc], [post_x, h + arm_h, zc], rng.uniform(0.015, 0.025), 10), "arm",
                 touches=[seat])
    rest_w = rng.uniform(0.05, 0.09)
    path = np.array([[-depth / 2 + 0.13, h + arm_h + 0.01, zc], [0, h + arm_h + 0.02, zc],
                     [post_x + 0.04, h + arm_h + 0.01, zc]])
    rest = b.add(P.sweep_rect(path, rest_w, 0.035, normal=Z), "arm", touches=[post])
    b.mirror([post, rest], normal=Z)
    if rng.random() < 0.6:
        _stretchers(b, rng, fl, bl, top, foot, r0)
    return b


@register("chair", "folding")
def folding(rng) -> ShapeBuilder:
    """Two crossing bars on each side (an X seen from the side), rungs between the feet, a thin
    seat and a back panel high on the rear bars."""
    b = ShapeBuilder("chair", "folding")
    width = rng.uniform(0.4, 0.48)
    depth = width * rng.uniform(0.85, 1.05)
    h = rng.uniform(0.42, 0.48)
    thick = rng.uniform(0.025, 0.04)
    seat = _seat(b, rng, width, depth, h, thick, cushion=False)
    r = rng.uniform(0.011, 0.016)
    zc = width / 2 - 0.6 * r  # the bars cut into the seat's sides
    spread = depth / 2 + rng.uniform(0.04, 0.1)
    back_h = rng.uniform(0.38, 0.5)
    f0, f1 = np.array([-spread, 0, zc]), np.array([depth / 2 - 0.02, h - thick / 2, zc])
    r0, r1 = np.array([spread, 0, zc]), np.array([-depth / 2 - 0.02, h + back_h, zc])
    front_bar = b.add(P.rod(f0, f1, r, 8), "leg", touches=[seat])
    back_bar = b.add(P.rod(r0, r1, r, 8), "leg", touches=[front_bar, seat])
    panel_h = rng.uniform(0.12, 0.2)
    top_y = h + back_h - panel_h / 2 - 0.02
    bx = r0[0] + (top_y / r1[1]) * (r1[0] - r0[0])
    panel = P.place(P.box([0.018, panel_h, 2 * zc + 1.2 * r]), P.rot(Z, np.arctan2(r0[0] - r1[0], r1[1])), [bx, top_y, 0])
    b.add(panel, "back", touches=[back_bar])
    (front_r, back_r) = b.mirror([front_bar, back_bar], normal=Z)
    y_r = rng.uniform(0.06, 0.14)
    for bar, bar_r, p0, p1 in ((front_bar, front_r, f0, f1), (back_bar, back_r, r0, r1)):
        x = p0[0] + (y_r / p1[1]) * (p1[0] - p0[0])
        b.add(P.rod([x, y_r, -zc - 0.5 * r], [x, y_r, zc + 0.5 * r], 0.8 * r, 8), "stretcher", touches=[bar, bar_r])
    return b


@register("chair", "swivel")
def swivel(rng) -> ShapeBuilder:
    b = ShapeBuilder("chair", "swivel")
    width = rng.uniform(0.45, 0.56)
    depth = width * rng.uniform(0.85, 1.0)
    h = rng.uniform(0.45, 0.52)
    thick = rng.uniform(0.06, 0.1)
    seat = _seat(b, rng, width, depth, h, thick, cushion=True)
    k = int(rng.integers(4, 7))
    hub_r = rng.uniform(0.08, 0.095)
    hub_y = rng.uniform(0.08, 0.11)
    hub = b.add(P.place(P.frustum(hub_r, hub_r * 0.8, 0.05, 16), None, [0, hub_y - 0.025, 0]), "base")
    col_r = rng.uniform(0.022, 0.028)
    b.add(P.frustum_between([0, hub_y, 0], [0, h - thick + 0.01, 0], col_r, col_r * 0.9, 12), "column",
                   touches=[hub, seat])
    reach = rng.uniform(0.26, 0.34)
    droop = rng.uniform(0.0, 0.03)
    spoke = b.add(P.sweep_rect(np.array([[hub_r - 0.012, hub_y, 0], [reach, hub_y - droop, 0]]), 0.03, 0.03,
                               normal=Y), "leg", touches=[hub])
    wr = rng.uniform(0.025, 0.035)
    wheel = b.add(P.place(P.cylinder_z(wr, 0.025, 12), None, [reach - 0.01, hub_y - droop - 0.015 - wr + 0.004, 0]),
                  "wheel", touches=[spoke])
    b.rotate([spoke, wheel], k, axis=Y, point=[0, 0, 0])
    back_h = rng.uniform(0.4, 0.6)
    lean = rng.uniform(0.02, 0.1)
    if rng.random() < 0.5:  # back on a support bar from under the seat
        bar = b.add(P.sweep_rect(np.array([[-0.08, h - thick + 0.005, 0], [-depth / 2 - 0.05, h - thick + 0.005, 0],
                                           [-depth / 2 - 0.05, h + 0.2, 0]]), 0.05, 0.02, normal=Z), "back",
                    touches=[seat])
        panel = P.place(P.rounded_box([0.05, back_h * 0.75, width * 0.9], 0.02), None,
                        [-depth / 2 - 0.03, h + 0.1 + back_h * 0.375, 0])
        b.add(panel, "back", touches=[bar])
    else:
        _panel_back(b, rng, seat, width, depth, h, back_h, lean, curved=True)
    if rng.random() < 0.6:  # arms
        zc = width / 2 + 0.02
        post = b.add(P.sweep_rect(np.array([[0.0, h - thick / 2, width / 2 - 0.05], [0.02, h - thick / 2, zc],
                                            [0.02, h + 0.2, zc]]), 0.04, 0.02, normal=X), "arm", touches=[seat])
        rest = b.add(P.place(P.rounded_box([depth * 0.42, 0.03, 0.06], 0.01), None, [0.04, h + 0.21, zc]), "arm",
                     touches=[post])
        b.mirror([post, rest], normal=Z)
    return b


@register("chair", "sofa")
def sofa(rng) -> ShapeBuilder:
    """A base block on the floor, a back, k seat cushions and k back cushions in translational
    rows, and two mirrored arms."""
    b = ShapeBuilder("chair", "sofa")
    k = int(rng.integers(2, 4))
    cw = rng.uniform(0.45, 0.53)
    width = k * cw
    depth = rng.uniform(0.7, 0.85)
    base_h = rng.uniform(0.2, 0.3)
    arm_w = rng.uniform(0.12, 0.18)
    base = b.add(P.place(P.box([depth, base_h, width]), None, [0, base_h / 2, 0]), "base")
    back_t = rng.uniform(0.12, 0.2)
    back_h = rng.uniform(0.4, 0.55)
    back = b.add(P.place(P.rounded_box([back_t, back_h, width], 0.03), None,
                         [-depth / 2 + back_t / 2, base_h + back_h / 2 - 0.01, 0]), "back", touches=[base])
    ch = rng.uniform(0.1, 0.16)
    cdepth = depth - back_t
    cushion = b.add(P.place(P.rounded_box([cdepth + 0.004, ch, cw + 0.004], ch * 0.3), None,
                            [depth / 2 - cdepth / 2, base_h + ch / 2 - 0.01, -width / 2 + cw / 2]),
                    "seat", touches=[base, back])
    seats = [m[0] for m in b.translate([cushion], k, step=[0, 0, cw])]
    for s0, s1 in zip(seats, seats[1:]):
        b.touch(s0, s1)
    bt, bh = rng.uniform(0.1, 0.16), back_h * rng.uniform(0.5, 0.75)
    pillow = b.add(P.place(P.rounded_box([bt, bh, cw - 0.12], 0.04), P.rot(Z, 0.12),
                           [-depth / 2 + back_t + bt / 2 - 0.012, base_h + ch - 0.015 + bh / 2, -width / 2 + cw / 2]),
                   "cushion", touches=[back])
    pillows = [m[0] for m in b.translate([pillow], k, step=[0, 0, cw])]
    for p_, s_ in zip(pillows, seats):
        b.touch(p_, s_)
    arm_h = rng.uniform(0.2, 0.3)
    arm = b.add(P.place(P.rounded_box([depth, base_h + arm_h, arm_w], 0.04), None,
                        [0, (base_h + arm_h) / 2, width / 2 + arm_w / 2 - 0.01]),
                "arm", touches=[base, back, seats[-1]])
    b.mirror([arm], normal=Z, external={seats[-1]: seats[0]})
    return b
