"""Airplanes: jet (airliner), straight-wing (propeller plane), fighter, delta-wing, swept-wing.

World frame: +x is the nose, +y up, z lateral; the mirror plane is z = 0. The fuselage is a loft
of ring sections along x (tail at x = 0, nose at x = 1 before normalisation). Wings and tail
planes are lofted airfoil sections; the left one (+z) is built and mirrored. Engines hang from
the wings on pylons (part of the engine part) or sit on the rear fuselage, and come in mirrored
pairs; four engines are an inner pair translated outboard, then mirrored (the right side's
translation is declared). Pods are toed in slightly so that a pod's mirror image is not also a
translated copy (an accidental symmetry the ground truth would not list).
"""
from __future__ import annotations

import numpy as np

from ..symmetry import Symmetry
from . import register
from .base import ShapeBuilder
from .bike import _X, _Y, _Z, _clearance, _p, _unit, circle, loft, obox, part

#: Labels the airplane generators use.
LABELS = frozenset({"fuselage", "wing", "engine", "fin", "tailplane", "propeller", "cockpit"})


# --- pieces -------------------------------------------------------------------------------------
class Fuselage:
    """A fuselage lofted along x from the tail (x = 0) to the nose (x = length).

    Stations: a tail cone over [0, x_tail] (radius from r_tail·R up to R, centre rising by y_up
    towards the tail), a constant barrel, and a nose over the last x_nose ("round", "point" or
    "blunt" — blunt ends in a flat face of radius r_blunt·R for a propeller). rz scales the
    section's width (z) against its height (y)."""

    def __init__(self, length, R, x_tail, x_nose, r_tail=0.12, y_up=0.0, nose="round", rz=1.0,
                 r_blunt=0.45, n=14, tail_power=1.6):
        self.length, self.R, self.rz = length, R, rz
        tt = np.array([0.0, 0.12, 0.3, 0.55, 0.8, 1.0])
        xs = list(tt * x_tail)
        rs = list(R * (r_tail + (1 - r_tail) * (1 - (1 - tt) ** tail_power)))
        ys = list(y_up * (1 - tt) ** 2)
        nt = np.array([0.0, 0.3, 0.55, 0.75, 0.9, 0.97]) if nose != "blunt" else np.array([0.0, 0.3, 0.6, 0.85, 1.0])
        x0 = length - x_nose
        for t in nt:
            if nose == "round":
                r = R * np.sqrt(max(1 - t ** 2, 0.0)) ** 0.9
                y = -0.12 * R * t
            elif nose == "point":
                r = R * (1 - t) ** 0.75 * (1 + 0.3 * t * (1 - t))
                y = -0.05 * R * t
            else:
                r = R * (r_blunt + (1 - r_blunt) * np.sqrt(max(1 - t ** 2, 0.0)))
                y = -0.05 * R * t
            xs.append(x0 + t * x_nose)
            rs.append(r)
            ys.append(y)
        self.xs, self.rs, self.ys = np.array(xs), np.array(rs), np.array(ys)
        rings = [circle(_p(x, y), _Y, _Z, r, r * rz, n=n) for x, r, y in zip(self.xs, self.rs, self.ys)]
        tip = _p(length, self.ys[-1]) if nose != "blunt" else None
        self.vf = loft(rings, cap0=_p(0.0, self.ys[0]), cap1=tip, outward=True)

    def radius(self, x) -> float:
        """Section half-height at x (the half-width is radius·rz)."""
        return float(np.interp(x, self.xs, self.rs))

    def center_y(self, x) -> float:
        return float(np.interp(x, self.xs, self.ys))


_XS = (1 - np.cos(np.linspace(0, np.pi, 8))) / 2  # chordwise stations, LE → TE


def _airfoil(le, chord, t, thick_dir):
    """(14, 3) closed airfoil polygon: LE at ``le``, chord along −x, symmetric thickness t·chord."""
    x = _XS
    half = t * chord * (1.4845 * np.sqrt(x) - 0.63 * x - 1.758 * x ** 2 + 1.4215 * x ** 3 - 0.518 * x ** 4)
    half = np.maximum(half, 0.0)
    top = le - np.outer(x * chord, _X) + np.outer(half, thick_dir)
    bot = le - np.outer(x * chord, _X) - np.outer(half, thick_dir)
    return np.concatenate([top, bot[-2:0:-1]])


def lifting_surface(sections, thick_dir=_Y):
    """A wing, tail plane or fin lofted through airfoil sections [(le (3,), chord, t/c), …]."""
    return loft([_airfoil(np.asarray(le, float), c, t, np.asarray(thick_dir, float)) for le, c, t in sections])


def _at(sections, frac):
    """Leading edge (3,), chord and absolute thickness of a wing (span along +z) at the spanwise
    fraction ``frac`` of its z extent (linear between sections)."""
    les = np.array([q[0] for q in sections])
    z = les[0, 2] + frac * (les[-1, 2] - les[0, 2])
    i = min(max(int(np.searchsorted(les[:, 2], z, side="right")) - 1, 0), len(sections) - 2)
    t = (z - les[i, 2]) / max(les[i + 1, 2] - les[i, 2], 1e-12)
    le = les[i] + t * (les[i + 1] - les[i])
    c = sections[i][1] + t * (sections[i + 1][1] - sections[i][1])
    th = (1 - t) * sections[i][2] * sections[i][1] + t * sections[i + 1][2] * sections[i + 1][1]
    return le, c, th


def _pod(front, length, r, n=12, nozzle=0.6, inlet=0.85):
    """A jet nacelle running back (−x) from its inlet at ``front``."""
    f = np.asarray(front, float)
    prof = ((0.0, inlet * r), (0.06, r), (0.45, r), (0.8, 0.85 * r), (1.0, nozzle * r))
    return loft([circle(f - t * length * _X, _Y, _Z, rr, n=n) for t, rr in prof], outward=False)


def _nozzle(front, length, r, n=12):
    """A jet exhaust nozzle running back (−x) from ``front`` (which sits inside the fuselage)."""
    f = np.asarray(front, float)
    prof = ((0.0, 0.95 * r), (0.55, r), (0.6, 0.97 * r), (1.0, 0.86 * r))
    return loft([circle(f - t * length * _X, _Y, _Z, rr, n=n) for t, rr in prof], outward=False)


def _turned(vf, pivot, angle):
    """A VF turned about the vertical axis through ``pivot`` (toe or splay of an engine)."""
    v, f = vf
    c, s = np.cos(angle), np.sin(angle)
    r = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
    return (v - pivot) @ r.T + pivot, f


def _propeller(hub, r_spinner, l_spinner, r_blade, n_blades, phase):
    """Spinner (pointing +x from ``hub``) and n flat pitched blades, as VFs of one part."""
    hub = np.asarray(hub, float)
    out = [loft([circle(hub + t * l_spinner * _X, _Y, _Z, r_spinner * rr, n=10)
                 for t, rr in ((-0.05, 0.96), (0.0, 1.0), (0.4, 0.85), (0.75, 0.5))], cap1=hub + l_spinner * _X)]
    chord = 0.2 * r_blade
    x_b = hub + 0.3 * l_spinner * _X
    pitch = np.radians(25)
    for i in range(n_blades):
        a = phase + 2 * np.pi * i / n_blades
        radial = np.array([0.0, np.cos(a), np.sin(a)])
        tang = np.cross(_X, radial)
        cdir = np.cos(pitch) * tang + np.sin(pitch) * _X
        tdir = _unit(np.cross(radial, cdir))
        secs = []
        for rr, cc in ((0.5 * r_spinner, 0.6), (1.2 * r_spinner, 1.0), (0.7 * r_blade, 0.8), (r_blade, 0.35)):
            c_, cen = cc * chord, x_b + rr * radial
            secs.append(np.array([cen + 0.5 * c_ * cdir, cen + 0.2 * c_ * cdir + 0.07 * c_ * tdir,
                                  cen - 0.5 * c_ * cdir, cen + 0.2 * c_ * cdir - 0.07 * c_ * tdir]))
        out.append(loft(secs))
    return out


def _tapered(root_le, c_root, c_tip, span, sweep, t_root, t_tip, rise, kink=None):
    """Sections of a left wing (span along +z): tip LE moved back by ``sweep`` and up by
    ``rise``; with ``kink`` (a span fraction) the inner trailing edge runs straight out to it."""
    root_le = np.asarray(root_le, float)
    tip_le = root_le + span * _Z - sweep * _X + rise * _Y
    sec = [(root_le, c_root, t_root)]
    if kink is not None:
        k_le = root_le + kink * (tip_le - root_le)
        k_c = max(k_le[0] - (root_le[0] - c_root), c_root + kink * (c_tip - c_root))
        sec.append((k_le, k_c, 0.5 * (t_root + t_tip)))
    sec.append((tip_le, c_tip, t_tip))
    return sec


def _fin_sections(root_le, c_root, c_tip, height, sweep, t=0.1, cant=0.0):
    """Sections of a vertical fin from root_le upward (canted outward toward +z by ``cant``)."""
    up = np.array([0.0, np.cos(cant), np.sin(cant)])
    root_le = np.asarray(root_le, float)
    return [(root_le, c_root, t), (root_le + height * up - sweep * _X, c_tip, t)], _unit(np.cross(_X, up)) * -1.0


# --- shared assembly ------------------------------------------------------------------------------
class _Plane:
    def __init__(self, sub, rng, fus: Fuselage, span_half_total: float, extra_length: float = 0.0):
        self.b = ShapeBuilder("airplane", sub)
        self.rng = rng
        self.fus = fus
        self.clr = _clearance(max(fus.length + extra_length, 2 * span_half_total))
        self.f = self.b.add(part(fus.vf), "fuselage")

    def wings(self, sections, label="wing"):
        w = self.b.add(part(lifting_surface(sections)), label, touches=[self.f])
        return w, self.b.mirror([w])[0]

    def fin(self, sections, thick_dir, touches=()):
        return self.b.add(part(lifting_surface(sections, thick_dir)), "fin", touches=[self.f, *touches])

    def tailplanes(self, sections, fins=(), meet=True, external=None, on_fuselage=True):
        """Left tail plane and its mirror; ``meet``: the roots lie on z = 0 and touch each other;
        on_fuselage: the roots are inside the fuselage (not on top of a T-tail fin)."""
        t = self.b.add(part(lifting_surface(sections)), "tailplane", touches=[self.f] * on_fuselage + list(fins))
        tr = self.b.mirror([t], external=external)[0]
        if meet:
            self.b.touch(t, tr)
        return t, tr

    def underwing_engines(self, wl, wr, sections, n_eng, r_e, l_e, etas):
        """Engines on pylons under the left wing at span fractions ``etas`` (1 or 2 of them),
        toed in a little; a second one is a translated copy; then all are mirrored."""
        U = self.rng.uniform
        le, c, th = _at(sections, etas[0])
        cy = le[1] - 0.5 * th - U(0.3, 0.55) * r_e - r_e
        front = _p(le[0] + U(0.25, 0.5) * l_e, cy, le[2])
        pyl_len = min(max(0.3 * c, 0.35 * l_e), 0.45 * _at(sections, etas[-1])[1])
        pyl = obox(_p(le[0] - 0.5 * pyl_len + 0.02 * c, 0.5 * (cy + le[1]), le[2]), np.eye(3),
                   [0.5 * pyl_len + 0.04 * c, 0.5 * (le[1] - cy), 0.16 * r_e])
        toe = -np.radians(U(1.2, 2.5))
        e = self.b.add(part(_turned(_pod(front, l_e, r_e), front, toe), _turned(pyl, front, toe)), "engine", touches=[wl])
        group = [e]
        step = None
        if n_eng == 4:
            step = _at(sections, etas[1])[0] - le
            group = [m[0] for m in self.b.translate([e], 2, step)]
        right = self.b.mirror(group, external={wl: wr})
        if step is not None:  # the right side's inner→outer translation
            self.b.declare(Symmetry.translation(step * _p(1, 1, -1), 2), [(right[0], right[1])])
        return group + right

    def canopy(self, x_rear, length, width, height):
        fus = self.fus
        rings = []
        for t, k in ((0.0, 0.25), (0.2, 0.8), (0.5, 1.0), (0.8, 0.8), (1.0, 0.2)):
            x = x_rear + t * length
            cy = fus.center_y(x) + 0.68 * fus.radius(x)
            rings.append(circle(_p(x, cy), _Y, _Z, k * height, k * width, n=10))
        return self.b.add(part(loft(rings, outward=True)), "cockpit", touches=[self.f])


def _conventional_tail(pl: _Plane, x_te, c_f, h_f, fin_sweep_deg, c_tp, span_tp, tp_sweep_deg, tp_dihedral_deg,
                       taper_f=0.45, taper_tp=0.45, t_f=0.11):
    """A fin on the centre line and tail planes meeting on z = 0 at the fin's root (they touch the
    fin, each other and the fuselage); roots at the tail-cone centre line."""
    fus = pl.fus
    x_tp_le = x_te + c_tp
    y0 = fus.center_y(x_te + 0.5 * c_tp)
    tp = _tapered(_p(x_tp_le, y0, 0.0), c_tp, taper_tp * c_tp, span_tp, span_tp * np.tan(np.radians(tp_sweep_deg)),
                  0.1, 0.09, span_tp * np.tan(np.radians(tp_dihedral_deg)))
    fin_le = _p(x_te + c_f, y0, 0.0)
    fs, fdir = _fin_sections(fin_le, c_f, taper_f * c_f, h_f, h_f * np.tan(np.radians(fin_sweep_deg)), t_f)
    fin = pl.fin(fs, fdir)
    pl.tailplanes(tp, fins=[fin])
    return fin


# --- sub-classes ----------------------------------------------------------------------------------
def _jet_like(rng, sub: str) -> ShapeBuilder:
    """Airliner ("jet") and strongly swept jets ("swept-wing": slimmer, often a T-tail with engines
    on the rear fuselage)."""
    U = rng.uniform
    swept = sub == "swept-wing"
    if swept:
        R, x_tail, x_nose = U(0.034, 0.046), U(0.25, 0.32), U(0.09, 0.12)
        b2, c_r, taper, sweep_deg = U(0.4, 0.55), U(0.14, 0.19), U(0.25, 0.4), U(36, 48)
        high = rng.random() < 0.5
        dih = U(-4, 0) if high else U(2, 5)
        t_tail = rng.random() < 0.6
        rear_eng = t_tail and rng.random() < 0.6
        kink = None
    else:
        R, x_tail, x_nose = U(0.048, 0.06), U(0.24, 0.3), U(0.1, 0.13)
        b2, c_r, taper, sweep_deg = U(0.42, 0.52), U(0.17, 0.23), U(0.2, 0.32), U(25, 34)
        high, dih, t_tail, rear_eng = False, U(4, 7), False, False
        kink = U(0.28, 0.38)
    fus = Fuselage(1.0, R, x_tail, x_nose, r_tail=0.12, y_up=U(0.3, 0.5) * R, nose="round", n=14)
    z0 = 0.36 * R
    pl = _Plane(sub, rng, fus, z0 + b2 + 0.02)
    clr = pl.clr
    z0 = max(z0, 0.6 * clr)
    x_le = U(0.56, 0.64) if not swept else U(0.55, 0.63)
    y_w = (0.5 if high else -0.5) * R
    wing = _tapered(_p(x_le, y_w, z0), c_r, taper * c_r, b2, b2 * np.tan(np.radians(sweep_deg)),
                    0.14, 0.1, b2 * np.tan(np.radians(dih)), kink=kink)
    wl, wr = pl.wings(wing)
    b = pl.b
    x_te = U(0.01, 0.03)
    c_f = U(0.16, 0.22)
    if rear_eng:  # pods beside the rear fuselage, clear of the (swept) wing's trailing edge
        r_e, l_e = U(0.022, 0.03), U(0.11, 0.15)
        x_front = x_le - c_r - clr - 0.02
        for _ in range(3):
            r_loc = max(fus.radius(x) * fus.rz for x in (x_front, x_front - l_e))
            z_e = r_loc + clr + r_e + 0.012
            te = min(le_[0] - c_ for le_, c_, _ in (_at(wing, max(z - z0, 0.0) / b2) for z in (z_e - r_e, z_e + r_e)))
            x_front = min(x_le - c_r, te) - clr - 0.02
        # their stub pylons (at least half a pod long) stay ahead of the fin's root
        c_f = min(U(0.13, 0.17), x_front - 0.58 * l_e - clr - 0.008 - x_te)
        rear_eng = c_f >= 0.09
        if not rear_eng:
            c_f = U(0.16, 0.22)
    # tail
    if t_tail:
        h_f = U(0.15, 0.2)
        y0 = fus.center_y(x_te + 0.5 * c_f) + 0.1 * fus.radius(x_te + 0.5 * c_f)
        tip_c = U(0.6, 0.8) * c_f
        fs, fdir = _fin_sections(_p(x_te + c_f, y0, 0.0), c_f, tip_c, h_f, h_f * np.tan(np.radians(U(38, 50))), 0.12)
        fin = pl.fin(fs, fdir)
        tip_le, _, _ = fs[1]
        c_tp = min(U(0.09, 0.12), 1.1 * tip_c)
        span_tp = U(0.13, 0.18)
        tp = _tapered(tip_le - 0.002 * _Y, c_tp, U(0.35, 0.5) * c_tp, span_tp,
                      span_tp * np.tan(np.radians(U(28, 38))), 0.1, 0.09, span_tp * np.tan(np.radians(U(-3, 2))))
        pl.tailplanes(tp, fins=[fin], on_fuselage=False)
    else:
        _conventional_tail(pl, x_te - 0.005, c_f, U(0.15, 0.2), U(35, 45), U(0.1, 0.13), U(0.15, 0.2), U(30, 38), U(4, 8))
    # engines
    if rear_eng:
        fin_le = fs[0][0][0]
        x_p0 = max(x_front - 0.65 * l_e, fin_le + clr + 0.008)
        x_p1 = x_front - 0.08 * l_e
        xm = 0.5 * (x_p0 + x_p1)
        y_e = fus.center_y(xm) + 0.25 * fus.radius(xm)
        z_in = min(0.5 * clr + 0.004, 0.8 * fus.radius(x_p0))
        front = _p(x_front, y_e, z_e)
        pyl = obox(_p(xm, y_e, 0.5 * (z_e + z_in)), np.eye(3), [0.5 * (x_p1 - x_p0), 0.22 * r_e, 0.5 * (z_e - z_in)])
        e = b.add(part(_pod(front, l_e, r_e), pyl), "engine", touches=[pl.f])
        b.mirror([e])
    else:
        n_eng = 4 if rng.random() < (0.3 if not swept else 0.35) else 2
        k = 0.85 if n_eng == 4 else 1.0
        r_e, l_e = k * U(0.026, 0.035), k * U(0.13, 0.17)
        if swept:
            r_e *= 0.85
        eta1 = max(U(0.3, 0.38), (R + r_e + clr + 0.015 - z0) / b2)
        etas = [eta1, eta1 + max(U(0.25, 0.32), (2 * r_e + clr + 0.02) / b2)]
        pl.underwing_engines(wl, wr, wing, n_eng, r_e, l_e, etas)
    return b


@register("airplane", "jet")
def jet(rng: np.random.Generator) -> ShapeBuilder:
    return _jet_like(rng, "jet")


@register("airplane", "swept-wing")
def swept_wing(rng: np.random.Generator) -> ShapeBuilder:
    return _jet_like(rng, "swept-wing")


@register("airplane", "straight-wing")
def straight_wing(rng: np.random.Generator) -> ShapeBuilder:
    """A light propeller plane: straight wings (high or low), a nose propeller or two wing
    engines with propellers, fin and tail planes."""
    U = rng.uniform
    twin = rng.random() < 0.25
    R = U(0.055, 0.07)
    fus = Fuselage(1.0, R, U(0.45, 0.55), U(0.1, 0.14), r_tail=0.15, y_up=U(0.3, 0.5) * R,
                   nose="round" if twin else "blunt", r_blunt=0.45, n=14, tail_power=1.3)
    b2, c_r = U(0.5, 0.66), U(0.13, 0.17)
    z0 = 0.3 * R
    pl = _Plane("straight-wing", rng, fus, z0 + b2 + 0.02, extra_length=0.0 if twin else 0.08)
    clr = pl.clr
    z0 = max(z0, 0.6 * clr)
    high = rng.random() < 0.55
    y_w = (0.62 if high else -0.55) * R
    wing = _tapered(_p(U(0.68, 0.76), y_w, z0), c_r, U(0.55, 1.0) * c_r, b2, b2 * np.tan(np.radians(U(-1, 3))),
                    0.15, 0.12, b2 * np.tan(np.radians(U(1, 4) if not high else U(0, 2))))
    wl, wr = pl.wings(wing)
    b = pl.b
    _conventional_tail(pl, U(0.006, 0.02), U(0.14, 0.2), U(0.14, 0.18), U(25, 40), U(0.09, 0.12), U(0.16, 0.22),
                       U(0, 8), U(0, 3), taper_f=U(0.45, 0.6), taper_tp=U(0.6, 0.9))
    n_bl = int(rng.choice([2, 3, 4], p=[0.4, 0.4, 0.2]))
    if not twin:
        r_sp = 0.42 * R
        pv = _propeller(_p(1.0 - 0.008, fus.ys[-1]), r_sp, U(0.05, 0.07), U(0.1, 0.14), n_bl, U(0, 2 * np.pi))
        b.add(part(pv), "propeller", touches=[pl.f])
    else:
        r_bl, r_n = U(0.09, 0.12), U(0.024, 0.032)
        eta = max(U(0.28, 0.36), (R + r_bl + clr + 0.015 - z0) / b2)
        le, c, th = _at(wing, eta)
        front = le + U(0.12, 0.18) * _X
        l_n = U(0.18, 0.24)
        toe = -np.radians(U(1.0, 2.0))
        nac = loft([circle(front - t * l_n * _X, _Y, _Z, rr * r_n, n=12) for t, rr in
                    ((0.0, 0.8), (0.08, 1.0), (0.5, 1.0), (1.0, 0.3))], outward=False)
        e = b.add(part(_turned(nac, front, toe)), "engine", touches=[wl])
        pv = _propeller(front - 0.006 * _X, 0.7 * r_n, 0.05, r_bl, min(n_bl, 3), U(0, 2 * np.pi))
        p = b.add(part([_turned(q, front, toe) for q in pv]), "propeller", touches=[e])
        b.mirror([e, p], external={wl: wr})
    return b


def _rear_nozzles(pl: _Plane, twin: bool, x_n0: float, rz: float):
    """One centre nozzle, or a splayed mirrored pair, from x_n0 (inside the tail) backward."""
    U = pl.rng.uniform
    fus, clr = pl.fus, pl.clr
    R = fus.radius(0.0)
    l_n = U(0.06, 0.09) + x_n0
    if not twin:
        e = pl.b.add(part(_nozzle(_p(x_n0, fus.center_y(0.0)), l_n, 0.62 * R)), "engine", touches=[pl.f])
        return [e]
    r_n = U(0.32, 0.4) * R * rz
    z_n = r_n + 0.5 * clr + 0.006
    if z_n + r_n > 0.97 * R * rz:
        r_n = (0.97 * R * rz - 0.5 * clr - 0.006) / 2
        z_n = r_n + 0.5 * clr + 0.006
    front = _p(x_n0, fus.center_y(0.0), z_n)
    e = pl.b.add(part(_turned(_nozzle(front, l_n, r_n), front, np.radians(U(1.5, 3.0)))), "engine", touches=[pl.f])
    return [e, pl.b.mirror([e])[0]]


@register("airplane", "fighter")
def fighter(rng: np.random.Generator) -> ShapeBuilder:
    """A jet fighter: long pointed nose, canopy, short trapezoidal wings, one or two fins (twin
    fins canted), tail planes (often), one or two rear nozzles."""
    U = rng.uniform
    twin_eng = rng.random() < 0.45
    rz = U(1.35, 1.55) if twin_eng else U(1.1, 1.3)
    R = U(0.04, 0.05)
    x_nose = U(0.26, 0.34)
    fus = Fuselage(1.0, R, U(0.08, 0.12), x_nose, r_tail=0.78, nose="point", rz=rz, n=14, tail_power=1.0)
    b2 = U(0.25, 0.33)
    z0 = 0.4 * R * rz
    pl = _Plane("fighter", rng, fus, z0 + b2 + 0.02, extra_length=0.1)
    clr = pl.clr
    b = pl.b
    x_n0 = 0.035
    _rear_nozzles(pl, twin_eng, x_n0, rz)
    surf_te = x_n0 + clr + 0.008
    twin_fin = rng.random() < 0.5
    with_tp = rng.random() < 0.7
    c_f, h_f = U(0.16, 0.22), U(0.15, 0.21)
    c_ft = U(0.04, 0.07)
    fin_sweep = (c_f - c_ft) * U(0.8, 1.0)
    if twin_fin:
        z_f = U(0.5, 0.65) * R * rz
        fs, fdir = _fin_sections(_p(surf_te + c_f, 0.0, z_f), c_f, c_ft, h_f, fin_sweep, 0.09, np.radians(U(10, 25)))
        fin = pl.fin(fs, fdir)
        fins = [fin, b.mirror([fin])[0]]
    else:
        fs, fdir = _fin_sections(_p(surf_te + c_f, 0.0, 0.0), c_f, c_ft, h_f, fin_sweep, 0.09)
        fins = [pl.fin(fs, fdir)]
    front_of_tail = surf_te + c_f
    if with_tp:
        c_tp, c_tt = U(0.11, 0.15), U(0.03, 0.05)
        span_tp = U(0.13, 0.18)
        z_tp = 0.0 if not twin_fin else max(0.35 * R * rz, 0.5 * clr + 0.004)
        tp = _tapered(_p(surf_te + c_tp, 0.0, z_tp), c_tp, c_tt, span_tp, (c_tp - c_tt) * U(0.7, 1.0),
                      0.08, 0.07, span_tp * np.tan(np.radians(U(-8, 0))))
        if twin_fin:
            pl.tailplanes(tp, fins=[fins[0]], meet=False, external={fins[0]: fins[1]})
        else:
            pl.tailplanes(tp, fins=fins)
        front_of_tail = max(front_of_tail, surf_te + c_tp)
    c_r = U(0.28, 0.36)
    x_le = front_of_tail + clr + 0.012 + c_r
    z0 = max(z0, 0.55 * clr)
    wing = _tapered(_p(x_le, U(-0.15, 0.1) * R, z0), c_r, U(0.04, 0.09), b2, b2 * np.tan(np.radians(U(38, 50))),
                    0.06, 0.05, b2 * np.tan(np.radians(U(-4, 0))))
    pl.wings(wing)
    l_c = U(0.14, 0.2)
    x_c = x_le + clr + 0.012
    if x_c + l_c > 1.0 - 0.2 * x_nose:
        x_c = 1.0 - 0.2 * x_nose - l_c
    pl.canopy(x_c, l_c, U(0.4, 0.5) * R * rz, U(0.75, 0.95) * R)
    return b


@register("airplane", "delta-wing")
def delta_wing(rng: np.random.Generator) -> ShapeBuilder:
    """One big triangular (sometimes double-delta) wing pair, a large fin, no tail planes; a rear
    nozzle with a canopy, or two under-wing engine nacelles."""
    U = rng.uniform
    rz = U(1.0, 1.2)
    R = U(0.042, 0.055)
    x_nose = U(0.25, 0.32)
    fus = Fuselage(1.0, R, U(0.1, 0.15), x_nose, r_tail=0.75, nose="point", rz=rz, n=14, tail_power=1.2)
    b2 = U(0.24, 0.32)
    z0 = 0.4 * R * rz
    pl = _Plane("delta-wing", rng, fus, z0 + b2 + 0.02, extra_length=0.1)
    clr = pl.clr
    b = pl.b
    z0 = max(z0, 0.55 * clr)
    rear_nozzle = rng.random() < 0.6
    x_te = (0.035 + clr + 0.01) if rear_nozzle else U(0.015, 0.04)
    c_r = U(0.5, 0.62)
    x_le = x_te + c_r
    y_w = U(-0.5, -0.38) * R  # a low wing leaves room for the fin's root above it
    # the fin root (see below) sits at the fuselage top over [x_te, x_te + 0.33]; keep the wing
    # roots clear of it
    y_top = min(fus.center_y(x) + fus.radius(x) for x in np.linspace(x_te, x_te + 0.33, 9)) - 0.004
    dy = y_top - (y_w + 0.5 * 0.05 * c_r)
    need = clr + 0.006
    if dy < need:
        z0 = max(z0, 0.5 * 0.07 * 0.33 + np.sqrt(need ** 2 - max(dy, 0.0) ** 2))
    if rng.random() < 0.4:  # double delta: a strongly swept strake, then the outer wing
        eta_k = U(0.3, 0.45)
        le_k = _p(x_le - eta_k * b2 * np.tan(np.radians(U(66, 74))), y_w, z0 + eta_k * b2)
        c_k = le_k[0] - x_te
        c_t = U(0.02, 0.05)
        le_t = _p(x_te + c_t, y_w + U(-0.01, 0.0), z0 + b2)
        wing = [(_p(x_le, y_w, z0), c_r, 0.05), (le_k, c_k, 0.045), (le_t, c_t, 0.04)]
    else:
        c_t = U(0.02, 0.05)
        wing = _tapered(_p(x_le, y_w, z0), c_r, c_t, b2, c_r - c_t - U(0.0, 0.04), 0.05, 0.04,
                        b2 * np.tan(np.radians(U(-3, 0))))
    wl, wr = pl.wings(wing)
    # the fin: its root just inside the fuselage's top line, clear of the wing roots below
    c_f, h_f, c_ft = U(0.25, 0.33), U(0.17, 0.24), U(0.04, 0.08)
    t_f = 0.07
    y_f = min(fus.center_y(x) + fus.radius(x) for x in np.linspace(x_te, x_te + c_f, 9)) - 0.004
    fs, fdir = _fin_sections(_p(x_te + c_f, y_f, 0.0), c_f, c_ft, h_f, c_f - c_ft - U(0.0, 0.03), t_f)
    pl.fin(fs, fdir)
    if rear_nozzle:
        _rear_nozzles(pl, False, 0.035, rz)
        l_c = U(0.13, 0.18)
        x_c = x_le + clr + 0.012
        if x_c + l_c <= 1.0 - 0.15 * x_nose and rng.random() < 0.8:
            pl.canopy(x_c, l_c, U(0.4, 0.5) * R * rz, U(0.75, 0.95) * R)
    else:  # Concorde-like paired engine boxes under the wing
        w_n, h_n = U(0.05, 0.065), U(0.035, 0.045)
        zc = max(z0 + U(0.32, 0.45) * b2, R * rz + clr + 0.5 * w_n + 0.012)
        le, c, th = _at(wing, (zc - z0) / b2)
        te_x = x_te + 0.01
        x0 = te_x - U(0.0, 0.04)
        x1 = min(le[0] - 0.15 * c, x0 + U(0.22, 0.3))
        top = le[1] - 0.2 * th
        nb = obox(_p(0.5 * (x0 + x1), top - 0.5 * h_n, le[2]), np.eye(3), [0.5 * (x1 - x0), 0.5 * h_n + 0.002, 0.5 * w_n])
        pivot = _p(x1, top, le[2])
        e = b.add(part(_turned(nb, pivot, -np.radians(U(1.0, 2.0)))), "engine", touches=[wl])
        b.mirror([e], external={wl: wr})
    return b
