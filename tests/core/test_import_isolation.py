import subprocess
import sys

FORBIDDEN = ("PySide6", "pyvistaqt", "vtkmodules.vtkRenderingOpenGL2", "pyvista", "shiboken6")


def test_core_does_not_import_qt_or_vtk_rendering():
    code = (
        "import sys, core, core.box, core.symmetry, core.hierarchy, core.dataset, core.formats, core.stats, core.cli\n"
        "from core.formats import load_dataset\n"
        f"bad = [m for m in {FORBIDDEN!r} if m in sys.modules]\n"
        "print(','.join(bad))\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "", f"core imported {r.stdout.strip()}"
