"""Mesh files the tests write (real files, read back by the code under test)."""


def write_obj(path, meshes, names):
    """An OBJ with one ``o`` group per part mesh."""
    with open(path, "w") as f:
        off = 1
        for name, m in zip(names, meshes):
            f.write(f"o {name}\n")
            for v in m.vertices:
                f.write("v %.6f %.6f %.6f\n" % tuple(v))
            for face in m.faces:
                f.write("f %d %d %d\n" % tuple(face + off))
            off += len(m.vertices)
