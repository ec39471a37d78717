"""Reading a user's segmented shape: one mesh per part, or GRASS part boxes from JSON.

* OBJ: parts are the file's ``o`` / ``g`` groups (read here: trimesh splits OBJ files by material
  only); a file without groups falls back to connected components.
* GLB / GLTF: parts are the scene's geometry nodes (with their transforms).
* PLY / STL / OFF (one mesh): parts are its connected components.
* JSON ``{"boxes": [[12 numbers], …]}``: GRASS part boxes, no surfaces; or a hierarchy as
  ``grass export shape … FILE.json``, the app's Export hierarchy and ``grass infer --json`` write
  it (nested ``{"type": "BOX" | "ADJ" | "SYM", …}``), whose parts are its expanded boxes.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import trimesh

from .box import OrientedBox
from .errors import GeometryError, GrassFormatError

MESH_SUFFIXES = {".obj", ".glb", ".gltf", ".ply", ".stl", ".off"}


#: coordinates beyond this are refused: squared in the box fitting, they overflow float64
MAX_COORDINATE = 1e12


def load_boxes_json(path: str | Path) -> list[OrientedBox]:
    path = Path(path)
    if not path.is_file():  # (a folder, a pipe that would block, a missing file)
        raise GrassFormatError("file not found" if not path.exists() else "not a regular file", path)
    from .hierarchy import allow_json_nesting

    allow_json_nesting()  # (a hierarchy written by export_hierarchy_json nests up to 2049 deep)
    try:
        data = json.loads(path.read_text())
    except RecursionError:
        raise GrassFormatError("not a box layout (JSON nested too deeply)", path) from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise GrassFormatError(f"not a readable JSON file ({e})", path) from None
    except ValueError as e:  # (an integer of thousands of digits: Python refuses to convert it)
        why = "a number with thousands of digits" if "digits" in str(e) else str(e).splitlines()[0][:100]
        raise GrassFormatError(f"not a box layout ({why})", path) from None
    if isinstance(data, dict) and "type" in data and "boxes" not in data:
        boxes = [b.to_vector() for b in _hierarchy_from_json(data, path).expanded_boxes()]
    else:
        boxes = data.get("boxes") if isinstance(data, dict) else None
    if not isinstance(boxes, list) or not boxes:
        raise GrassFormatError('expected {"boxes": [[12 numbers], …]} with at least one box, '
                               'or a hierarchy ({"type": "BOX" | "ADJ" | "SYM", …})', path)
    out = []
    for i, b in enumerate(boxes):
        try:
            v = np.asarray(b, dtype=float)
            if v.shape == (12,) and np.all(np.isfinite(v)) and np.abs(v).max() > MAX_COORDINATE:
                raise GeometryError(f"values beyond ±{MAX_COORDINATE:g}: scale the layout down")
            out.append(OrientedBox.from_vector(v))
        except (GeometryError, ValueError, TypeError, OverflowError) as e:
            raise GrassFormatError(f"box {i}: {e}", path) from None
    return out




def _hierarchy_from_json(data: dict, path: Path):
    """The Hierarchy a nested JSON tree describes (BOX: ``box``, 12 numbers; ADJ: two
    ``children``; SYM: one child and ``parameters``, the GRASS 8-D vector), read without recursion."""
    from .errors import HierarchyError
    from .hierarchy import Hierarchy

    ops, boxes, syms = [], [], []
    stack = [(data, False, "the root")]  # (node, children done, where), for a post-order walk
    while stack:
        node, done, where = stack.pop()
        if not isinstance(node, dict) or node.get("type") not in ("BOX", "ADJ", "SYM"):
            raise GrassFormatError(f"{where}: a node must be an object with type BOX, ADJ or SYM", path)
        kind, kids = node["type"], node.get("children", [])
        want = {"BOX": 0, "ADJ": 2, "SYM": 1}[kind]
        if not isinstance(kids, list) or len(kids) != want:
            got = f"{len(kids)}" if isinstance(kids, list) else f"a {type(kids).__name__}, not a list"
            raise GrassFormatError(f"{where}: a{'n' if kind == 'ADJ' else ''} {kind} node must have {want} "
                                   f"child{'ren' if want != 1 else ''}, this one has {got}", path)
        if done or kind == "BOX":
            ops.append({"BOX": 0, "ADJ": 1, "SYM": 2}[kind])
            key, size = ("box", 12) if kind == "BOX" else ("parameters", 8)
            if kind != "ADJ":
                try:
                    v = np.asarray(node.get(key), dtype=float)
                except (TypeError, ValueError, OverflowError):
                    v = np.zeros(0)
                if v.shape != (size,) or not np.all(np.isfinite(v)):
                    raise GrassFormatError(f"{where}: a {kind} node needs {key!r}, {size} finite numbers", path)
                (boxes if kind == "BOX" else syms).append(v)
            continue
        stack.append((node, True, where))
        for i, c in reversed(list(enumerate(kids))):  # the left child is taken first
            stack.append((c, False, f"{where} → child {i}"))
    try:
        h = Hierarchy.from_ops(np.array(ops), np.array(boxes), np.array(syms))
    except (HierarchyError, GeometryError) as e:
        raise GrassFormatError(f"not a valid hierarchy ({e})", path) from None
    return h


def _read_obj_groups(path: Path) -> list[tuple[str, trimesh.Trimesh]]:
    verts: list[list[float]] = []
    # faces by group name, in the order the groups first get a face: in OBJ a group named again
    # (g a … g b … g a) goes on, so its faces are one part; faces before any o / g are "default"
    groups: dict[str, list[list[int]]] = {}
    current = "default"
    with open(path, "r", errors="replace") as f:
        for lineno, line in enumerate(f, 1):
            parts = line.split()
            if not parts:
                continue
            tag = parts[0]
            try:
                if tag == "v":
                    if len(parts) < 4:  # x y z [w | r g b]: fewer than three coordinates is no vertex
                        raise ValueError("a vertex needs three coordinates")
                    v = [float(x) for x in parts[1:4]]
                    if not all(np.isfinite(v)):
                        raise GrassFormatError(f"line {lineno}: a vertex coordinate is not a finite number", path)
                    verts.append(v)
                elif tag in ("o", "g"):
                    current = " ".join(parts[1:]) or f"part{len(groups)}"
                elif tag == "f":
                    idx = []
                    for tok in parts[1:]:
                        k = int(tok.split("/")[0])
                        idx.append(k - 1 if k > 0 else len(verts) + k)
                    faces = groups.setdefault(current, [])
                    for j in range(1, len(idx) - 1):  # fan-triangulate polygons
                        faces.append([idx[0], idx[j], idx[j + 1]])
            except (ValueError, IndexError):
                raise GrassFormatError(f"line {lineno}: malformed '{tag}' statement", path) from None
    v = np.asarray(verts, dtype=float).reshape(-1, 3)
    out = []
    for name, faces in groups.items():
        if not faces:
            continue
        fa = np.asarray(faces, dtype=np.int64)
        if fa.min() < 0 or fa.max() >= len(v):
            raise GrassFormatError(f"group {name!r}: a face refers to a vertex that does not exist", path)
        used, inv = np.unique(fa, return_inverse=True)
        out.append((name, trimesh.Trimesh(v[used], inv.reshape(-1, 3), process=False)))
    return out


def _gltf_node_order(path: Path) -> dict[str, int]:
    """{node name: its index in the file's ``nodes``} of a GLB / glTF file, so that parts come in
    the file's order; {} when the JSON cannot be read (then trimesh's order stands)."""
    try:
        if path.suffix.lower() == ".glb":
            with open(path, "rb") as f:
                head = f.read(20)
                size = int.from_bytes(head[12:16], "little")
                if head[:4] != b"glTF" or head[16:20] != b"JSON" or size > 64 << 20:
                    return {}
                doc = json.loads(f.read(size))
        else:
            doc = json.loads(path.read_text())
        nodes = doc.get("nodes", []) if isinstance(doc, dict) else []
        return {n["name"]: i for i, n in enumerate(nodes) if isinstance(n, dict) and isinstance(n.get("name"), str)}
    except (OSError, ValueError, RecursionError, UnicodeDecodeError):
        return {}


def load_parts(path: str | Path) -> tuple[list[trimesh.Trimesh], list[str]]:
    """Part meshes and their names from a segmented mesh file (see the module docstring)."""
    path = Path(path)
    if not path.is_file():
        raise GrassFormatError("file not found" if not path.exists() else "not a regular file (a folder?)", path)
    suffix = path.suffix.lower()
    if suffix not in MESH_SUFFIXES:
        raise GrassFormatError(f"unsupported mesh format {suffix!r} (use {', '.join(sorted(MESH_SUFFIXES))})", path)
    if suffix == ".obj":
        named = _read_obj_groups(path)
        if len(named) > 1:
            return [m for _, m in named], [n for n, _ in named]
        meshes = [m for _, m in named]
    else:
        try:
            import warnings

            with warnings.catch_warnings():  # NaN or huge coordinates: numpy's cast warnings inside trimesh;
                warnings.simplefilter("ignore", RuntimeWarning)  # the values are checked below, with a message
                loaded = trimesh.load(str(path), process=False)
        except Exception as e:
            raise GrassFormatError(f"not a readable {suffix[1:].upper()} file ({type(e).__name__}: {e})", path) from None
        if isinstance(loaded, trimesh.Scene):
            meshes, names = [], []
            rank = _gltf_node_order(path) if suffix in (".glb", ".gltf") else {}
            nodes = list(loaded.graph.nodes_geometry)  # (trimesh's order: not the file's)
            nodes = sorted(nodes, key=lambda n: (rank.get(n, len(rank)), nodes.index(n)))
            for node in nodes:
                transform, geom = loaded.graph[node]
                g = loaded.geometry.get(geom)
                if isinstance(g, trimesh.Trimesh) and len(g.faces):
                    m = g.copy()
                    m.apply_transform(transform)
                    meshes.append(m)
                    names.append(str(node))
            if len(meshes) > 1:
                return meshes, names
        elif isinstance(loaded, trimesh.Trimesh):
            meshes = [loaded]
        else:
            raise GrassFormatError("the file holds no triangle mesh", path)
    if not meshes or sum(len(m.faces) for m in meshes) == 0:
        raise GrassFormatError("the file holds no triangles", path)
    for m in meshes:
        f = np.asarray(m.faces)
        if len(f) and (f.min() < 0 or f.max() >= len(m.vertices)):
            raise GrassFormatError("a face refers to a vertex that does not exist", path)
        if not np.isfinite(np.asarray(m.vertices, float)).all():  # (before welding, which would warn on them)
            raise GrassFormatError("the mesh has non-finite (NaN or infinite) vertex coordinates", path)
    whole = trimesh.util.concatenate(meshes) if len(meshes) > 1 else meshes[0].copy()
    whole.merge_vertices()  # STL stores each triangle's own corners: weld them before splitting
    comps = whole.split(only_watertight=False)
    comps = [c for c in comps if len(c.faces)]
    return comps, [f"component{i}" for i in range(len(comps))]
