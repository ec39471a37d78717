"""Part geometry synthesis (§6, core.partgeom): how long it takes to give structures part meshes,
and what training costs.

Run by hand:  python benchmarks/part_geometry.py [--geometry assets/ae.geometry.pt] [--count 16] [--threads 2]

Prints, for --count structures sampled from the shipped model: the time per structure of the
whole synthesis (Studio.with_geometry: SARF, GeoMap → GeoDec for every leaf in one batch,
marching cubes per leaf, copies carried to the symmetry members) and its parts — SARF, the
networks, the meshing — each the best of --repeats runs; one closed mesh per structure
(Studio.whole_meshes) at 64, 128 and 192 global cells, and of ten data-set shapes' own part
meshes; then the time to voxelize one training part (the first 20 shapes of the default data set) and one training step (batch 64).
"""
from __future__ import annotations

import argparse
import time

import numpy as np
import torch


def studio_own(s):
    from core.studio import own_volumes

    return own_volumes(s)


def best(f, repeats: int) -> float:
    out = []
    for _ in range(repeats):
        t = time.perf_counter()
        f()
        out.append(time.perf_counter() - t)
    return min(out)


def main() -> None:
    from core.assets import DEFAULT_DATASET, DEFAULT_GEOMETRY
    from core.formats import load_dataset
    from core.partgeom.sarf import sarf_features
    from core.partgeom.train import build_part_set, predict
    from core.partgeom.voxels import grid_mesh
    from core.studio import Studio

    ap = argparse.ArgumentParser()
    ap.add_argument("--geometry", default=str(DEFAULT_GEOMETRY))
    ap.add_argument("--count", type=int, default=16)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    studio = Studio.load()
    studio.load_geometry(args.geometry)
    net, ae = studio.geometry, studio.model
    structs = studio.sample(args.count, seed=0)
    hs = [s.hierarchy for s in structs]
    leaves = sum(len(h.leaves()) for h in hs)
    boxes = sum(len(s.view) for s in structs)
    whole = best(lambda: studio.with_geometry(structs), args.repeats)
    with torch.no_grad():
        t_sarf = best(lambda: sarf_features(ae, hs), args.repeats)
        feats = np.concatenate(sarf_features(ae, hs))
    t_net = best(lambda: predict(net, sarf=feats), args.repeats)
    grids = predict(net, sarf=feats)
    from core.partgeom.synthesize import CELLS_PER_SHAPE
    from core.structure.adjacency import shape_extent

    lb = [(leaf.box, shape_extent(h.expanded_boxes()) / CELLS_PER_SHAPE) for h in hs for leaf in h.leaves()]
    t_mesh = best(lambda: [grid_mesh(g, b, cell=c) for g, (b, c) in zip(grids, lb)], args.repeats)
    t_full = best(lambda: [grid_mesh(g, b) for g, (b, _) in zip(grids, lb)], args.repeats)
    tri = sum(len(m.faces) for s in studio.with_geometry(structs) for m in s.meshes) / len(structs)
    tri_full = sum(len(m.faces) for m in (grid_mesh(g, b) for g, (b, _) in zip(grids, lb)) if m is not None)
    n = len(structs)
    print(f"{n} sampled structures, {leaves} leaves, {boxes} boxes; {args.threads} threads; "
          f"grid {net.config.resolution}³")
    print(f"synthesis, whole: {1000 * whole / n:.1f} ms per structure ({1000 * whole / boxes:.2f} ms per box)")
    print(f"  SARF (encoder): {1000 * t_sarf / n:.1f} ms per structure")
    print(f"  GeoMap → GeoDec, all leaves in one batch: {1000 * t_net / n:.1f} ms per structure "
          f"({1000 * t_net / leaves:.2f} ms per leaf)")
    print(f"  marching cubes at the shape's extent / {CELLS_PER_SHAPE}: {1000 * t_mesh / leaves:.2f} ms per leaf "
          f"(every grid at full resolution: {1000 * t_full / leaves:.2f} ms)")
    print(f"triangles per structure: {tri:,.0f} (leaves at full resolution, before symmetry copies: "
          f"{tri_full / len(structs):,.0f})")
    from core.partgeom.volume import RESOLUTION, whole_mesh
    from core.studio import shape_structure

    print("one solid per structure (Studio.whole_meshes: the part volumes embedded in one global volume):")
    for res in sorted({64, RESOLUTION, 192}):
        t_whole = best(lambda: studio.whole_meshes(structs, res), args.repeats)
        solids = studio.whole_meshes(structs, res)
        closed = sum(m.is_watertight for m in solids)
        print(f"  {res} cells: {1000 * t_whole / n:.1f} ms per structure, {np.mean([len(m.faces) for m in solids]):,.0f} "
              f"triangles, {closed} of {n} closed")
    ds = load_dataset(DEFAULT_DATASET, max_hierarchies=1)
    own = [shape_structure(ds[int(i)]) for i in np.linspace(0, len(ds) - 1, min(10, len(ds)))]
    t_own = best(lambda: [whole_mesh(studio_own(s)) for s in own], 1)
    print(f"  a data-set shape's own part meshes, voxelized then embedded ({RESOLUTION} cells): "
          f"{1000 * t_own / len(own):.0f} ms per shape ({len(own)} shapes)")
    t = time.perf_counter()
    parts = build_part_set(ae, ds, list(range(20)), net.config.resolution)
    print(f"voxelizing a training part: {1000 * (time.perf_counter() - t) / len(parts):.1f} ms "
          f"({len(parts)} parts of 20 shapes, one process)")
    opt = torch.optim.Adam(net.parameters(), 1e-4)
    v = torch.from_numpy(parts.voxels[:64]).float()
    s = torch.from_numpy(parts.sarf[:64])
    net.train()

    def step(synthesis: bool):
        code = net.encode(v)
        guess = net.map(s)
        bce = torch.nn.functional.binary_cross_entropy_with_logits
        loss = bce(net.decode(code), v) + torch.nn.functional.mse_loss(guess, code)
        if synthesis:  # the shipped training's third loss (GeometryTrainConfig.synthesis_weight)
            loss = loss + bce(net.decode(guess), v)
        opt.zero_grad()
        loss.backward()
        opt.step()
    step(True)
    print(f"training step, batch {len(v)}: {1000 * best(lambda: step(True), 5):.0f} ms with the synthesis loss "
          f"(the default), {1000 * best(lambda: step(False), 5):.0f} ms with the paper's two losses")


if __name__ == "__main__":
    main()
