import numpy as np
import pytest
import trimesh
from hypothesis import given, settings, strategies as st

from core.errors import GeometryError
from core.procedural import primitives as P
from core.structure.evaluate import congruent_boxes_equal
from core.structure.fitting import fit_box
from core.symmetry import reflection_matrix

from ..strategies import rotations, vec3

PARTS = {
    "tapered round leg": lambda: P.frustum(0.03, 0.018, 0.45, 12),
    "square cushion": lambda: P.rounded_box([0.5, 0.08, 0.5], 0.02),
    "slat": lambda: P.box([0.02, 0.4, 0.05]),
    "curved back": lambda: P.sweep_rect(np.array([[0.05 * (z / 0.25) ** 2, 0, z] for z in np.linspace(-0.25, 0.25, 7)]),
                                        0.45, 0.03, normal=(0, 1, 0)),
    "wing": lambda: P.wing(0.4, 0.15, 0.8, 0.3, 0.05),
    "tyre": lambda: P.torus(0.3, 0.04),
}


def _moved(mesh, r, t, mirror):
    m = P.place(mesh, r, t)
    return P.mirrored(m, [0, 0, 1]) if mirror else m


@pytest.mark.parametrize("name", list(PARTS))
@given(r=rotations(), t=vec3, mirror=st.booleans())
@settings(max_examples=15, deadline=None)
def test_congruent_parts_get_congruent_boxes(name, r, t, mirror):
    mesh = PARTS[name]()
    box = fit_box(mesh)
    moved = fit_box(_moved(mesh, r, t, mirror))
    rr = (reflection_matrix([0, 0, 1]) @ r) if mirror else r
    tt = (reflection_matrix([0, 0, 1]) @ t) if mirror else t
    assert congruent_boxes_equal(box.transformed(rr, tt), moved, rel=0.01)


def test_box_is_tight_and_ordered():
    box = fit_box(P.place(P.box([0.1, 0.5, 0.2]), P.rot([0, 1, 0], 0.3), [1, 2, 3]))
    assert np.allclose(box.lengths, [0.5, 0.2, 0.1], atol=1e-9)
    assert np.allclose(box.center, [1, 2, 3], atol=1e-9)
    assert abs(box.axes[0] @ [0, 1, 0]) > 0.999999


def test_tapered_leg_axis_points_to_the_thick_end():
    leg = fit_box(P.frustum(0.05, 0.01, 0.5, 12))  # thick at y = 0
    assert leg.axes[0] @ [0, 1, 0] < -0.999


def test_flat_part_gives_a_zero_thickness_box():
    quad = trimesh.Trimesh([[0, 0, 0], [1, 0, 0], [1, 0, 2], [0, 0, 2]], [[0, 1, 2], [0, 2, 3]], process=False)
    box = fit_box(quad)
    assert np.allclose(sorted(box.lengths), [0, 1, 2], atol=1e-9)


@pytest.mark.parametrize("mesh, msg", [
    (trimesh.Trimesh(np.zeros((0, 3)), np.zeros((0, 3), int), process=False), "empty"),
    (trimesh.Trimesh([[0, 0, np.nan], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]], process=False), "non-finite"),
    (trimesh.Trimesh([[0.5, 0.5, 0.5]] * 3, [[0, 1, 2]], process=False), "single point"),
])
def test_bad_meshes_raise_geometry_error(mesh, msg):
    with pytest.raises(GeometryError, match=msg):
        fit_box(mesh)


def test_a_dense_sphere_is_fitted_from_a_sample_of_its_hull():
    import trimesh

    from core.structure import fitting

    m = trimesh.creation.icosphere(subdivisions=6)  # 40962 vertices, every one on the hull
    sample = fitting._hull_sample(np.asarray(m.vertices))
    assert len(sample) == fitting.HULL_SAMPLE
    assert np.allclose(np.linalg.norm(sample, axis=1), 1.0)  # hull vertices only
    b = fitting.fit_box(m)
    assert np.allclose(b.lengths, 2.0, atol=0.02)  # the extents are measured on every vertex
    small = trimesh.creation.icosphere(subdivisions=2)  # few vertices: all of them, as before
    assert len(fitting._hull_sample(np.asarray(small.vertices))) == len(small.vertices)
