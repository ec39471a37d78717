"""Hypothesis strategies shared by the core tests."""
from __future__ import annotations

import numpy as np
from hypothesis import strategies as st

from core.box import OrientedBox, orthonormal_frame

finite = st.floats(-2.0, 2.0, allow_nan=False, allow_infinity=False)
positive = st.floats(0.01, 2.0, allow_nan=False, allow_infinity=False)
vec3 = st.tuples(finite, finite, finite).map(np.array)


@st.composite
def unit_vectors(draw):
    v = draw(st.tuples(finite, finite, finite).filter(lambda t: np.linalg.norm(t) > 0.1))
    v = np.array(v)
    return v / np.linalg.norm(v)


@st.composite
def rotations(draw):
    a = draw(unit_vectors())
    b = draw(unit_vectors().filter(lambda u: abs(np.dot(u, a)) < 0.95))
    return orthonormal_frame(a, b).T  # columns orthonormal, det +1


@st.composite
def boxes(draw):
    axes = draw(rotations()).T
    return OrientedBox(draw(vec3), np.array(draw(st.tuples(positive, positive, positive))), axes)
