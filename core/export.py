"""Writing a shape out: part meshes (or boxes) to OBJ / GLB / PLY / STL, a hierarchy to JSON.

* GLB and OBJ keep one node (object) per part, named ``part_<i>`` or by its label;
* PLY and STL hold one mesh, the parts concatenated;
* every file is written to a temporary file and renamed, so a failure leaves nothing behind.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .atomic import atomic_path, atomic_write_text
from .box import OrientedBox
from .errors import GeometryError, GrassWriteError
from .hierarchy import Hierarchy, NodeType

MESH_FORMATS = {".obj": "obj", ".glb": "glb", ".ply": "ply", ".stl": "stl"}


def boxes_as_meshes(boxes: list[OrientedBox]):
    """One closed triangle mesh (trimesh) per box."""
    return [b.to_trimesh() for b in boxes]


def part_names(count: int, labels: list[str] | None = None) -> list[str]:
    """Unique node names: ``<label>_<i>`` when labels are given, else ``part_<i>``."""
    if labels is not None and len(labels) == count:
        return [f"{lab}_{i}" for i, lab in enumerate(labels)]
    return [f"part_{i}" for i in range(count)]


def export_meshes(path: str | Path, meshes, names: list[str] | None = None) -> Path:
    """Write part meshes to ``path``; the format follows the suffix (.obj .glb .ply .stl).

    Raises GrassWriteError for an unknown suffix, GeometryError for no parts or empty or
    non-finite meshes."""
    import trimesh

    path = Path(path)
    fmt = MESH_FORMATS.get(path.suffix.lower())
    if fmt is None:
        raise GrassWriteError(f"{path}: unknown mesh format {path.suffix!r}; use one of {', '.join(MESH_FORMATS)}")
    meshes = list(meshes)
    if not meshes:
        raise GeometryError("nothing to export: the shape has no parts")
    for i, m in enumerate(meshes):
        if len(m.vertices) == 0 or len(m.faces) == 0:
            raise GeometryError(f"part {i} has an empty mesh")
        if not np.all(np.isfinite(m.vertices)):
            raise GeometryError(f"part {i} has non-finite vertices")
    names = names or part_names(len(meshes))
    if len(names) != len(meshes) or len(set(names)) != len(names):
        raise GrassWriteError("part names must be unique, one per part")
    if fmt in ("glb", "obj"):
        scene = trimesh.Scene()
        for name, m in zip(names, meshes):
            if fmt == "obj":  # geometry only: a material or texture would be a separate file, left dangling
                m = trimesh.Trimesh(np.asarray(m.vertices), np.asarray(m.faces), process=False)
            scene.add_geometry(m, node_name=name, geom_name=name)
        data = scene.export(file_type=fmt)
    else:
        data = trimesh.util.concatenate(meshes).export(file_type=fmt)
    if isinstance(data, str):
        data = data.encode()
    with atomic_path(path, suffix=path.suffix) as tmp:
        Path(tmp).write_bytes(data)
    return path


def hierarchy_dict(h: Hierarchy, box_part: np.ndarray | None = None, node_parts: dict | None = None) -> dict:
    """Nested JSON-ready dict: nodes have ``type`` and ``children``; BOX leaves ``box`` (12-D) and
    ``part`` when known; SYM nodes ``symmetry`` (kind), ``fold``, ``parameters`` (8-D GRASS
    vector) and ``members``, every part the group covers, when that is known: from ``box_part``
    (per expanded box, as :func:`core.structure_view.structure_view` gives it) or from
    ``node_parts`` ({id(node): parts}, as hierarchy inference records it). Built bottom-up, not
    by recursion, so that however deep a hierarchy is it is written."""
    from .structure_view import structure_view

    view = structure_view(h)
    if box_part is not None:
        view.box_part = np.asarray(box_part, np.int64)
    order = h.post_order()
    built: dict[int, dict] = {}
    for k, node in enumerate(order):  # (post order: children before their parent)
        info = view.nodes[k]
        if info.type is NodeType.BOX:
            out = {"type": "BOX", "box": node.box.to_vector().round(6).tolist()}
            if node.part is not None:
                out["part"] = int(node.part)
        else:
            out = {"type": info.type.name, "children": [built.pop(c) for c in info.children]}
            if info.type is NodeType.SYM:
                out.update({"symmetry": info.kind, "fold": info.fold,
                            "parameters": np.round(node.vector(), 6).tolist()})
                if node_parts is not None and id(node) in node_parts:
                    out["members"] = sorted(int(q) for q in node_parts[id(node)])
                elif box_part is not None:
                    out["members"] = view.parts_of(k).tolist()
        built[k] = out
    return built[view.root]


def export_hierarchy_json(path: str | Path, h: Hierarchy, box_part: np.ndarray | None = None) -> Path:
    """Write :func:`hierarchy_dict` as JSON (atomically)."""
    from .hierarchy import allow_json_nesting

    path = Path(path)
    allow_json_nesting()
    atomic_write_text(path, json.dumps(hierarchy_dict(h, box_part), indent=1))
    return path


def export_structure(s, path: str | Path) -> Path:
    """Write a structure (:class:`core.studio.Structure`): its part meshes — or its boxes as
    meshes when it has none — for .glb / .obj / .ply / .stl, its hierarchy for .json."""
    path = Path(path)
    if path.suffix.lower() == ".json":
        v = s.view
        return export_hierarchy_json(path, s.hierarchy, v.box_part if (v.box_part >= 0).any() else None)
    if path.suffix.lower() not in MESH_FORMATS:
        raise GrassWriteError(f"{path}: write .json (the hierarchy) or a mesh ({', '.join(MESH_FORMATS)})")
    return export_meshes(path, *s.export_meshes())


def export_structures(parent: str | Path, names, structures, fmt: str = "glb", solids=None,
                      check=None, progress=None) -> Path:
    """A new folder in ``parent`` (the first of ``names`` not taken) holding, per structure,
    ``sample_<i>.<fmt>`` (its part meshes or boxes, or ``solids[i]``, one closed mesh, when given)
    and ``sample_<i>.json`` (its hierarchy), and ``codes.npy`` (their root codes) when every one
    has a code. Written whole or not at all (:class:`core.atomic.AtomicFolder`); ``check()``,
    called between structures, may raise to stop, leaving nothing; ``progress(done, total)`` after
    each. The folder's path."""
    from .atomic import AtomicFolder

    structures = list(structures)
    if not structures:
        raise GeometryError("no structures to export")
    if "." + fmt.lower() not in MESH_FORMATS:
        raise GrassWriteError(f"unknown mesh format {fmt!r}; use one of {', '.join(f[1:] for f in MESH_FORMATS)}")
    if solids is not None and len(solids) != len(structures):
        raise GeometryError(f"{len(solids)} solids for {len(structures)} structures")
    with AtomicFolder(parent, names) as f:
        width = len(str(len(structures) - 1))
        for i, s in enumerate(structures):
            if check is not None:
                check()
            mesh = f.stage / f"sample_{i:0{width}d}.{fmt.lower()}"
            if solids is not None:
                export_meshes(mesh, [solids[i]], ["shape"])
            else:
                export_structure(s, mesh)
            export_structure(s, f.stage / f"sample_{i:0{width}d}.json")
            if progress is not None:
                progress(i + 1, len(structures))
        if all(s.code is not None for s in structures):
            np.save(f.stage / "codes.npy", np.stack([np.asarray(s.code, np.float32) for s in structures]))
    return f.path
