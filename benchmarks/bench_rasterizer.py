"""Renders per second of Sec. 4.3's differentiable rasterizer against pyvista's hard render of
the same mesh and poses, the PTN-like voxel renderer and the nano-CNN's cost.

    .venv/bin/python benchmarks/bench_rasterizer.py [--sizes 16,32,64,128,256] [--views 16]
        [--triangles 1000] [--batch 8] [--dense] [--voxel-side 32] [--depth-samples 64]

One procedural model in the pose world's units (major dimension 6), its ``--triangles`` widest
triangles, ``--views`` grid-rig-like cameras (height 1.5, 10-15 units away) at each square size
with the original renderer's focal length (35/32 of the size). Per size: forward renders per
second and forward + backward (the gradient with respect to the poses) of
:func:`vehicles.pose.rasterizer.render` in batches of ``--batch`` poses (tiles; ``--dense``:
every pixel against every triangle, the original's way), on the GPU when there is one; and
pyvista's instance pass (no normals) for the same poses, with every triangle; the voxel
renderer (:mod:`vehicles.pose.voxels`, a ``--voxel-side``^3 grid of the same model, ray-max over
``--depth-samples``) forward and forward + backward; the frozen nano-CNN
(:class:`vehicles.pose.nets.NanoCNN`, untrained weights: the cost does not depend on them) on
the raw output, forward. Ratios are against pyvista in the same run. Best of ``--repeats``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from timing import best_time  # noqa: E402

from vehicles.meshes import ModelSettings, make_models  # noqa: E402
from vehicles.meshes.build import standardised  # noqa: E402
from vehicles.pose import voxels  # noqa: E402
from vehicles.pose.nets import NanoCNN, frozen  # noqa: E402
from vehicles.pose.rasterizer import render, widest_triangles  # noqa: E402
from vehicles.pose.train import device  # noqa: E402
from vehicles.scenes.camera import Intrinsics, look_at  # noqa: E402
from vehicles.scenes.render import Instance, Renderer  # noqa: E402


def main(argv=None) -> int:
    import torch

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sizes", default="16,32,64,128,256")
    p.add_argument("--views", type=int, default=16)
    p.add_argument("--triangles", type=int, default=1000)
    p.add_argument("--batch", type=int, default=8)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--dense", action="store_true")
    p.add_argument("--tile", type=int, default=0, help="tile side (px); 0: the default")
    p.add_argument("--voxel-side", type=int, default=32)
    p.add_argument("--depth-samples", type=int, default=64)
    a = p.parse_args(argv)
    model = make_models(ModelSettings(per_family=1))[0]
    vertices, _ = standardised(model)
    tri_all = vertices[model.faces]
    tri = widest_triangles(tri_all, a.triangles)
    rng = np.random.default_rng(0)
    angles = rng.uniform(0, 2 * np.pi, a.views)
    dist = rng.uniform(10, 15, a.views)
    poses = np.stack([look_at(np.array([d * np.cos(t), d * np.sin(t), 1.5]), np.zeros(3))
                      for t, d in zip(angles, dist, strict=True)])
    dev = device()
    tile = {"tile": a.tile} if a.tile > 0 else {}
    tri_t = torch.tensor(tri, dtype=torch.float32, device=dev)
    grid = torch.tensor(voxels.occupancy(tri_all, a.voxel_side), device=dev)
    nano = frozen(NanoCNN()).to(dev)
    print(f"model: {model.family}, {len(tri)} of {len(tri_all)} triangles; {a.views} views, "
          f"batch {a.batch}, device {dev}, {'dense' if a.dense else 'tiles'}, best of {a.repeats}")
    print(f"{'size':>6} {'forward/s':>10} {'fwd+bwd/s':>10} {'pyvista/s':>10} {'fwd/pyv':>8} "
          f"{'voxel/s':>9} {'vox+bwd/s':>10} {'nano/s':>9}")
    for size in (int(s) for s in a.sizes.split(",")):
        intr = Intrinsics.centred(size, size, 35.0 * size / 32.0)
        k = torch.tensor(intr.K, dtype=torch.float32, device=dev)

        def forward(k=k, size=size):
            with torch.no_grad():
                for i in range(0, a.views, a.batch):
                    pose = torch.tensor(poses[i:i + a.batch], dtype=torch.float32, device=dev)
                    render(tri_t, pose, k, size, size, dense=a.dense, **tile)
            if dev.type == "cuda":
                torch.cuda.synchronize()

        def backward(k=k, size=size):
            for i in range(0, a.views, a.batch):
                pose = torch.tensor(poses[i:i + a.batch], dtype=torch.float32, device=dev,
                                    requires_grad=True)
                render(tri_t, pose, k, size, size, dense=a.dense, **tile).sum().backward()
            if dev.type == "cuda":
                torch.cuda.synchronize()

        def voxel(k=k, size=size, grad=False):
            for i in range(0, a.views, a.batch):
                pose = torch.tensor(poses[i:i + a.batch], dtype=torch.float32, device=dev,
                                    requires_grad=grad)
                if grad:
                    voxels.render(grid, pose, k, size, size,
                                  depth_samples=a.depth_samples).sum().backward()
                else:
                    with torch.no_grad():
                        voxels.render(grid, pose, k, size, size, depth_samples=a.depth_samples)
            if dev.type == "cuda":
                torch.cuda.synchronize()

        raw = torch.rand(a.batch, 1, size, size, device=dev)

        def post(raw=raw):
            with torch.no_grad():
                for _ in range(0, a.views, a.batch):
                    nano(raw)
            if dev.type == "cuda":
                torch.cuda.synchronize()

        fwd = best_time(forward, a.repeats) / a.views
        vox = best_time(voxel, a.repeats) / a.views
        vox_b = best_time(lambda: voxel(grad=True), a.repeats) / a.views
        nano_t = best_time(post, a.repeats) / a.views
        bwd = best_time(backward, a.repeats) / a.views
        with Renderer(size, size) as r:
            faces = np.arange(len(tri_all) * 3).reshape(-1, 3)
            r.set_scene([Instance(tri_all.reshape(-1, 3), faces,
                                  np.full((len(tri_all), 3), 200, np.uint8), 1)])
            r.render(poses[0], intr, near=0.1, far=100.0, normals=False)  # warm-up

            def hard(r=r, intr=intr):
                for pose in poses:
                    r.render(pose, intr, near=0.1, far=100.0, normals=False)

            pv = best_time(hard, a.repeats) / a.views
        print(f"{size:>6} {1 / fwd:>10.1f} {1 / bwd:>10.1f} {1 / pv:>10.1f} {pv / fwd:>8.2f} "
              f"{1 / vox:>9.1f} {1 / vox_b:>10.1f} {1 / nano_t:>9.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
