"""Render the README's part geometry pictures (§6, core.partgeom).

Run by hand:  python docs/make_geometry_gallery.py [--geometry assets/ae.geometry.pt]
Writes docs/partgeom/held_out.png — for one held-out shape per category (shapes the shipped
autoencoder and part geometry networks never trained on), its real part meshes beside the part
meshes synthesised for its boxes alone —, docs/partgeom/interpolation.png — the structures decoded
between two held-out chairs of different sub-classes (codes fitted as the app fits them), with
synthesised part meshes —, docs/partgeom/samples.png — the first five
structures sampled from the shipped model (--seed, --spread), synthesised part meshes beside their
boxes — and docs/partgeom/solid.png — three of those held-out shapes' synthesised part meshes beside
the one closed mesh the part volumes make in one global volume (``Studio.whole_meshes``).
``--only NAME …`` writes only those pictures.
"""
from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from PIL import Image

from core.assets import DEFAULT_DATASET, DEFAULT_GEOMETRY, DEFAULT_MODEL
from core.formats import load_dataset
from core.model.train import load_checkpoint, recorded_split
from core.procedural.dataset import shape_meshes
from core.render import render_shape
from core.studio import Studio, shape_structure

OUT = Path(__file__).resolve().parent / "partgeom"


def _row(tiles: list[Path], out: Path) -> None:
    images = [Image.open(t).convert("RGB") for t in tiles]
    w, h = images[0].size
    row = Image.new("RGB", (w * len(images), h), "white")
    for k, t in enumerate(images):
        row.paste(t, (k * w, 0))
    row.save(out, optimize=True)
    print(f"wrote {out}")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--geometry", default=str(DEFAULT_GEOMETRY))
    ap.add_argument("--width", type=int, default=440)
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--spread", type=float, default=0.5)
    ap.add_argument("--only", nargs="+", choices=("held_out", "interpolation", "samples", "solid"))
    args = ap.parse_args()
    want = set(args.only or ("held_out", "interpolation", "samples", "solid"))
    studio = Studio.load(DEFAULT_MODEL)
    studio.load_geometry(args.geometry)
    ds = load_dataset(DEFAULT_DATASET, max_hierarchies=1)
    held = recorded_split(load_checkpoint(DEFAULT_MODEL), ds, DEFAULT_MODEL).validation
    OUT.mkdir(parents=True, exist_ok=True)
    size = (args.width, args.width // 2)
    with tempfile.TemporaryDirectory() as tmp:
        if "solid" in want:
            tiles = []
            for cat in ("chair", "bike", "airplane"):
                i = next(k for k in held if ds[k].category == cat)
                s = studio.with_geometry([shape_structure(ds[i], index=i, meshes=False)])[0]
                (solid,) = studio.whole_meshes([s])
                parts, whole = Path(tmp) / f"{cat}_parts.png", Path(tmp) / f"{cat}_solid.png"
                render_shape(parts, meshes=s.meshes, size=(size[0] // 2, size[1]),
                             title=f"{ds[i].name}: {len(s.meshes)} part meshes")
                closed = "closed" if solid.is_watertight else "NOT closed"
                render_shape(whole, meshes=[solid], size=(size[0] // 2, size[1]),
                             title=f"one solid: {len(solid.faces):,} triangles, {closed}")
                p = Path(tmp) / f"{cat}_pair.png"
                _row([parts, whole], p)
                tiles.append(p)
            _row(tiles, OUT / "solid.png")
        if not want & {"held_out", "interpolation", "samples"}:
            return
        tiles = []
        for cat in ("chair", "bike", "airplane", "candelabra", "excavator"):
            i = next(k for k in held if ds[k].category == cat)
            s = shape_structure(ds[i], index=i, meshes=False)
            synth = studio.with_geometry([s])[0]
            p = Path(tmp) / f"{cat}.png"
            # left: the real part meshes; right: the synthesised ones (drawn as the "boxes" panel's
            # neighbour: render_shape puts meshes left, so two renders are pasted side by side)
            real, made = Path(tmp) / f"{cat}_real.png", Path(tmp) / f"{cat}_made.png"
            render_shape(real, meshes=shape_meshes(ds[i]), size=(size[0] // 2, size[1]), title=f"{ds[i].name}: real")
            render_shape(made, meshes=synth.meshes, size=(size[0] // 2, size[1]), title="synthesised from its boxes")
            _row([real, made], p)
            tiles.append(p)
        _row(tiles, OUT / "held_out.png")
        tiles = []
        chairs = [k for k in held if ds[k].category == "chair"]
        a = chairs[0]
        b = next(k for k in chairs if ds[k].subclass != ds[a].subclass)
        za, zb = studio.refined_codes([ds[a].hierarchy, ds[b].hierarchy])
        ts = [0.0, 0.25, 0.5, 0.75, 1.0]
        for t, s in zip(ts, studio.with_geometry(studio.interpolate(za, zb, ts))):
            p = Path(tmp) / f"t_{t}.png"
            render_shape(p, meshes=s.meshes, boxes=s.view.boxes, size=size,
                         title=f"{ds[a].subclass} to {ds[b].subclass}, t = {t:g}")
            tiles.append(p)
        _row(tiles, OUT / "interpolation.png")
        tiles = []
        samples = studio.with_geometry(studio.sample(5, seed=args.seed, spread=args.spread))
        for k, s in enumerate(samples):
            p = Path(tmp) / f"sample_{k}.png"
            render_shape(p, meshes=s.meshes, boxes=s.view.boxes, size=size, title=f"sample {args.seed}:{k}, spread {args.spread:g}")
            tiles.append(p)
        _row(tiles, OUT / "samples.png")


if __name__ == "__main__":
    main()
