"""Helpers shared by the generator tests."""
from core.procedural import SUBCLASSES, generate


def shape_of(cat: str, sub: str, i: int, seed: int):
    """The i-th generated shape of sub-class ``sub`` (indices pick sub-classes round-robin)."""
    s = generate(cat, SUBCLASSES[cat].index(sub) + len(SUBCLASSES[cat]) * i, seed)
    assert s.subclass == sub
    return s


def indices_of(s, label: str) -> list[int]:
    return [i for i, lab in enumerate(s.labels) if lab == label]
