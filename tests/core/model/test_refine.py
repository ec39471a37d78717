import subprocess
import sys

import torch

from core.model.refine import _Adam


def test_the_code_optimizer_takes_torch_adams_steps():
    """refine's own Adam (see its docstring for why it is not torch.optim.Adam) moves a tensor
    exactly as torch.optim.Adam does, step for step, on a badly scaled quadratic."""
    g = torch.Generator().manual_seed(0)
    target = torch.randn(3, 8, generator=g)
    scale = torch.logspace(-2, 2, 8)
    a = torch.zeros(3, 8, requires_grad=True)
    b = torch.zeros(3, 8, requires_grad=True)
    ours, theirs = _Adam(a, 0.05), torch.optim.Adam([b], lr=0.05)
    for _ in range(60):
        for z in (a, b):
            z.grad = None
            (scale * (z - target) ** 2).sum().backward()
        ours.step()
        theirs.step()
        torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-6)
    assert (a - target).abs().max() < (target.abs().max())  # it moved towards the minimum


def test_refining_codes_imports_no_compiler():
    """Fitting a code (what the app does for each end point) does not import torch._dynamo, whose
    first import holds the GIL long enough to freeze the window."""
    code = """
import sys
from core.assets import DEFAULT_DATASET
from core.formats import load_dataset
from core.studio import Studio
studio = Studio.load(None)  # the shipped model, as the app loads it
ds = load_dataset(DEFAULT_DATASET)
studio.refined_codes([ds[0].hierarchy], steps=3)
print("torch._dynamo" in sys.modules)
"""
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    assert r.stdout.strip() == "False"
