"""Benchmark of the driver-attention models (dreyeve.models), run on demand.

    .venv/bin/python benchmarks/bench_models.py [--threads 2] [--quick]

For each preset (``paper``: the thesis's C3D; ``fast``: the same encoder on every second frame;
``separable``: (2+1)D depthwise-separable convolutions, every second frame) at two sizes, the thesis's (width 1, 112 px streams, 448 px output) and the ``default``
profile's (width 0.125, 32 px streams, 64 px output), and for each model (one RGB branch, the
multi-branch model, COARSE+FINE), it measures in a fresh subprocess:

* parameters;
* training steps/s (forward on both streams, KLD or MSE, backward, Adam step) at the batch of
  the row (1 at the thesis's size, 8 at the default's), best of the timed steps after one
  warm-up step;
* inference clips/s of ``predict`` (the refined map only), batch 1 and 16 at the default size,
  batch 1 at the thesis's size;
* the subprocess's peak resident memory (MiB), which the training step dominates.

Inputs are random tensors of the clip loader's shapes (the loader has its own benchmark,
``bench_clips.py``). The ratios printed last compare each other preset with ``paper`` measured in the same
run; the GPU is used when one exists. ``--quick`` skips the thesis-size training steps (about a
minute each on 2 cores).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import subprocess
import sys
import time

#: (label, width, stream, full, train batch, inference batches)
SIZES = {
    "thesis": (1.0, 112, 448, 1, (1,)),
    "default": (0.125, 32, 64, 8, (1, 16)),
}
MODELS = ("branch", "multibranch", "coarse_fine")
PRESETS = ("paper", "fast", "separable")


def measure(preset: str, model_kind: str, size: str, threads: int, train: bool) -> dict:
    """One row, measured in this process (called in a subprocess per row)."""
    import dataclasses

    import torch

    from dreyeve import models
    from dreyeve.training import loop

    torch.set_num_threads(threads)
    torch.manual_seed(0)
    width, stream, full, train_batch, infer_batches = SIZES[size]
    resolution = stream / 112
    settings = {"branch": {"builder": "branch", "modality": "rgb"},
                "multibranch": {"builder": "multibranch"},
                "coarse_fine": {"builder": "coarse_fine", "mode": "coarse_fine"}}[model_kind]
    model = models.build_model(**settings, preset=preset, width=width, resolution=resolution)
    preset_sizes = dataclasses.replace(model.preset, full_size=full)
    device = loop.pick_device()
    model = model.to(device)

    def batch(n: int) -> dict:
        g = torch.Generator().manual_seed(n)
        out = {}
        for m in model.modalities:
            c = models.MODALITY_CHANNELS[m]
            t = preset_sizes.clip_length
            out[f"{m}_resized"] = torch.randn(n, c, t, stream, stream, generator=g)
            out[f"{m}_cropped"] = torch.randn(n, c, t, stream, stream, generator=g)
            out[f"{m}_last"] = torch.randn(n, c, 1, full, full, generator=g)
        for name, side in (("resized", stream), ("cropped", stream), ("full", full)):
            target = torch.rand(n, 1, side, side, generator=g)
            out[f"target_{name}"] = target / target.sum(dim=(-2, -1), keepdim=True)
        return {k: v.to(device) for k, v in out.items()}

    def sync() -> None:
        if device.type == "cuda":
            torch.cuda.synchronize()

    row = {"preset": preset, "model": model_kind, "size": size, "width": width,
           "stream_px": stream, "full_px": full, "params": models.parameter_count(model),
           "device": str(device), "threads": threads}
    if train:
        optimiser = torch.optim.Adam(model.parameters(), lr=1e-4)
        data = batch(train_batch)
        model.train()
        times = []
        for _ in range(1 + (2 if size == "thesis" else 4)):
            start = time.perf_counter()
            optimiser.zero_grad(set_to_none=True)
            loss = model.loss(model(data, crop=True), data)
            loss.backward()
            optimiser.step()
            sync()
            times.append(time.perf_counter() - start)
        row["train_batch"] = train_batch
        row["train_steps_per_s"] = 1.0 / min(times[1:])
        row["train_clips_per_s"] = train_batch / min(times[1:])
    model.eval()
    for n in infer_batches:
        data = batch(n)
        times = []
        with torch.inference_mode():
            for _ in range(1 + 3):
                start = time.perf_counter()
                model.predict(data)
                sync()
                times.append(time.perf_counter() - start)
        row[f"infer_clips_per_s_batch{n}"] = n / min(times[1:])
    row["peak_rss_mib"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return row


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--threads", type=int, default=os.cpu_count() or 1,
                   help="torch threads (default: every core)")
    p.add_argument("--quick", action="store_true", help="skip the thesis-size training steps")
    p.add_argument("--row", help=argparse.SUPPRESS)  # internal: measure one row, print JSON
    return p.parse_args(argv)


def main(argv=None) -> int:
    args = parse_args(argv)
    if args.row:
        preset, model_kind, size, train = args.row.split(",")
        print(json.dumps(measure(preset, model_kind, size, args.threads, train == "1")))
        return 0
    print(f"dreyeve models benchmark: {platform.processor() or platform.machine()}, "
          f"{os.cpu_count()} CPUs, {args.threads} torch threads, python {platform.python_version()}")
    rows = []
    for size in SIZES:
        for model_kind in MODELS:
            for preset in PRESETS:
                train = not (args.quick and size == "thesis")
                command = [sys.executable, __file__, "--threads", str(args.threads), "--row",
                           f"{preset},{model_kind},{size},{int(train)}"]
                result = subprocess.run(command, capture_output=True, text=True, check=True)
                row = json.loads(result.stdout.strip().splitlines()[-1])
                rows.append(row)
                print(f"{size:>8} {model_kind:>12} {preset:>9}: {row['params']:>11,} params, "
                      f"train {row.get('train_steps_per_s', float('nan')):7.2f} steps/s "
                      f"(batch {row.get('train_batch', '-')}), infer "
                      + ", ".join(f"{row[k]:7.1f} clips/s ({k.rsplit('batch', 1)[1]})"
                                  for k in row if k.startswith("infer_"))
                      + f", peak {row['peak_rss_mib']:.0f} MiB", flush=True)
    by_key = {(r["size"], r["model"], r["preset"]): r for r in rows}
    for variant in PRESETS[1:]:
        print(f"\n{variant} / paper, same size and model (measured above):")
        for size in SIZES:
            for model_kind in MODELS:
                paper, other = by_key[(size, model_kind, "paper")], by_key[(size, model_kind, variant)]
                infer = [k for k in paper if k.startswith("infer_")]
                ratios = ", ".join(f"infer x{other[k] / paper[k]:.2f} ({k.rsplit('batch', 1)[1]})"
                                   for k in infer)
                train = (f"train x{other['train_steps_per_s'] / paper['train_steps_per_s']:.2f}, "
                         if "train_steps_per_s" in paper else "")
                print(f"{size:>8} {model_kind:>12}: params x{other['params'] / paper['params']:.2f}, "
                      f"{train}{ratios}, "
                      f"memory x{other['peak_rss_mib'] / paper['peak_rss_mib']:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
