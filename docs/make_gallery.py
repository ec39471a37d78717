"""Render the README gallery: one shape per sub-class, part meshes beside their boxes.

Run by hand:  python docs/make_gallery.py [--data assets/default_dataset.npz]
Writes docs/gallery/<category>.png (one row per category).
"""
from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from PIL import Image

from core.formats import load_dataset
from core.procedural import CATEGORIES, SUBCLASSES
from core.procedural.dataset import shape_meshes
from core.render import render_shape

OUT = Path(__file__).resolve().parent / "gallery"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", default=str(Path(__file__).resolve().parents[1] / "assets" / "default_dataset.npz"))
    ap.add_argument("--width", type=int, default=440)
    args = ap.parse_args()
    ds = load_dataset(args.data)
    OUT.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        for cat in CATEGORIES:
            tiles = []
            for sub in SUBCLASSES[cat]:
                shape = next(s for s in ds if s.category == cat and s.subclass == sub)
                p = Path(tmp) / f"{cat}_{sub}.png"
                render_shape(p, meshes=shape_meshes(shape), boxes=shape.part_boxes(), size=(args.width, args.width // 2),
                             title=f"{sub} ({len(shape.parts)} parts)")
                tiles.append(Image.open(p).convert("RGB"))
            w, h = tiles[0].size
            row = Image.new("RGB", (w * len(tiles), h), "white")
            for k, t in enumerate(tiles):
                row.paste(t, (k * w, 0))
            row.save(OUT / f"{cat}.png", optimize=True)
            print(f"wrote {OUT / f'{cat}.png'}")


if __name__ == "__main__":
    main()
