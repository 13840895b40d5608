"""Renders per second of the vehicle world's off-screen renderer at the sizes Chapter 4 uses.

    .venv/bin/python benchmarks/bench_vehicle_render.py [--sizes 64,128,256] [--views 30]

For each square size, one renderer draws one model (about 7,000 triangles) from ``--views``
turntable viewpoints; a "render" is one full :meth:`vehicles.scenes.render.Renderer.render`
(RGB, instance + depth, normal passes, read back as arrays), the unit every rig pays per image.
Prints the best of ``--repeats`` timings per size as renders/s, and the RGB pass alone (one
draw and read-back) for reference. 64 px: tests and ci; 128 px: Secs. 4.3 and 4.4 (the
original renderer and Warp and Learn); 256 px: Table 4.4's largest renderer resolution.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from timing import best_time  # noqa: E402

from vehicles.meshes import ModelSettings, make_models  # noqa: E402
from vehicles.scenes.camera import Intrinsics, viewpoint_pose  # noqa: E402
from vehicles.scenes.render import Instance, Lighting, Renderer  # noqa: E402


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sizes", default="64,128,256")
    p.add_argument("--views", type=int, default=30)
    p.add_argument("--repeats", type=int, default=3)
    a = p.parse_args(argv)
    model = make_models(ModelSettings(per_family=1))[0]
    centre = (model.vertices.min(axis=0) + model.vertices.max(axis=0)) / 2
    poses = [viewpoint_pose(az, 15.0, 3.0 * model.extent[0], centre)
             for az in np.linspace(0, 360, a.views, endpoint=False)]
    light = Lighting()
    print(f"model: {model.family}, {model.n_triangles} triangles; {a.views} views, "
          f"best of {a.repeats}")
    print(f"{'size':>6} {'renders/s':>10} {'ms/render':>10} {'RGB pass/s':>11}")
    for size in (int(s) for s in a.sizes.split(",")):
        intr = Intrinsics.centred(size, size, 2.4 * size)
        with Renderer(size, size) as renderer:
            renderer.set_scene([Instance(model.vertices, model.faces, model.face_colours(), 1)])
            renderer.render(poses[0], intr, light)  # warm-up: shaders, buffers

            def all_views(r=renderer, i=intr):
                for pose in poses:
                    r.render(pose, i, light)

            def rgb_only(r=renderer, i=intr):
                r._show("rgb")
                for pose in poses:
                    r._camera(pose, i, 0.05, 500.0)
                    r._grab()

            full = best_time(all_views, a.repeats) / len(poses)
            rgb = best_time(rgb_only, a.repeats) / len(poses)
        print(f"{size:>6} {1 / full:>10.1f} {1000 * full:>10.2f} {1 / rgb:>11.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
