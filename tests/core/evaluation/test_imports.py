import subprocess
import sys


def test_evaluation_imports_no_qt_and_no_pyplot():
    code = ("import sys\n"
            "import core.evaluation.cli, core.evaluation.rules, core.evaluation.consistency, core.evaluation.retrieval\n"
            "import core.evaluation.partial, core.evaluation.generation, core.evaluation.d2\n"
            "bad = [m for m in ('PySide6', 'pyvista', 'pyvistaqt', 'matplotlib.pyplot', 'shiboken6') if m in sys.modules]\n"
            "print(','.join(bad))\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == ""
