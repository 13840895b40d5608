"""Benchmark of the clip loader (dreyeve.preprocess.clips) against one training step (run on
demand).

    .venv/bin/python benchmarks/bench_clips.py [--root DIR] [--full 64 --precrop 64 --stream 32]
        [--width 0.25] [--batches 24] [--steps 6]

1. Without ``--root``, generates a small synthetic world into a temporary folder
   (``python -m dreyeve.synth``, ``--runs``, ``--frames``, ``--scale``). The caches go to a
   temporary data folder unless ``--cache-dir`` is given, so they are built from scratch; the
   build is timed per modality (each modality's caches added to the previous ones) and
   extrapolated to the default world (74 runs of 300 frames) per process.
2. Clips per second delivered by ``DataLoader(ClipDataset(..., "train"), batch_size=8)``
   with 1 and 2 workers, random training samples (drawn with replacement, one epoch), every
   modality of the spec with all streams and targets, timed after two warm-up batches, and the loader's resident memory (the main process and its
   workers; the memory-mapped cache pages it touched count in it).
3. Steps per second of one training step (forward, backward, Adam step; batch 8) of a COARSE
   stream at the same sizes, on the GPU when there is one: ``dreyeve.models`` does not exist
   yet, so the COARSE module of dreyeve-dataset-and-protocol.md (section 5) is built here with torch
   layers: 3x3x3 convolutions of 64, pool (1,2,2), 128, pool (2,2,2), 256, 256, pool (2,2,2),
   512, 512, a pool collapsing time, bilinear upsampling x8 and a 3x3 convolution to one
   channel (ReLU), channel widths multiplied by ``--width``. One such branch per modality the
   loader serves (its own weights, outputs summed as the multi-branch model sums its branches),
   run on the cropped and the resized streams, KLD against each stream's target (thesis Alg. 1
   without the REFINE modules).

Prints clips/s of the loader, steps/s and clips/s consumed by training, their ratio, the
caches' sizes on disk and the loader's resident memory.
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

#: The default world of ``params/default.yaml``: runs and frames per run.
DEFAULT_WORLD_FRAMES = 74 * 300


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--root", help="dataset root (default: generate a small synthetic world)")
    p.add_argument("--runs", default="1,2,38", help="runs of the generated world")
    p.add_argument("--frames", type=int, default=80, help="frames per run of the generated world")
    p.add_argument("--scale", type=float, default=0.25, help="scale of the generated world")
    p.add_argument("--cache-dir", help="data folder of the caches (default: a temporary one)")
    p.add_argument("--full", type=int, default=64, help="full size (px)")
    p.add_argument("--precrop", type=int, default=64, help="pre-crop size (px)")
    p.add_argument("--stream", type=int, default=32, help="stream size (px)")
    p.add_argument("--modalities", default="rgb,flow,seg", help="modalities the loader serves")
    p.add_argument("--segmentation", default="degraded", help="segmentation source kind")
    p.add_argument("--width", type=float, default=0.25, help="COARSE channel width factor")
    p.add_argument("--batch", type=int, default=8)
    p.add_argument("--batches", type=int, default=48, help="timed loader batches per setting")
    p.add_argument("--steps", type=int, default=6, help="timed training steps")
    p.add_argument("--build-workers", type=int, default=1, help="processes building caches")
    p.add_argument("--seed", type=int, default=0)
    return p.parse_args(argv)


def coarse_module(width: float, in_channels: int = 3):
    """The COARSE stream (dreyeve-dataset-and-protocol.md, section 5), channel widths times ``width``:
    (B, in_channels, T, S, S) clips -> (B, 1, S, S) maps; T a multiple of 4, S of 8."""
    import torch
    from torch import nn

    def channels(n: int) -> int:
        return max(1, round(n * width))

    def conv(cin: int, cout: int) -> list:
        return [nn.Conv3d(cin, cout, 3, padding=1), nn.ReLU(inplace=True)]

    c64, c128, c256, c512 = (channels(n) for n in (64, 128, 256, 512))

    class Coarse(nn.Module):
        def __init__(self):
            super().__init__()
            self.encoder = nn.Sequential(
                *conv(in_channels, c64), nn.MaxPool3d((1, 2, 2)),
                *conv(c64, c128), nn.MaxPool3d((2, 2, 2)),
                *conv(c128, c256), *conv(c256, c256), nn.MaxPool3d((2, 2, 2)),
                *conv(c256, c512), *conv(c512, c512))
            self.head = nn.Sequential(nn.Conv2d(c512, 1, 3, padding=1), nn.ReLU())

        def forward(self, clip: torch.Tensor) -> torch.Tensor:
            features = self.encoder(clip)
            features = features.amax(dim=2)  # max over the T/4 steps left: (B, C, S/8, S/8)
            features = nn.functional.interpolate(features, scale_factor=8, mode="bilinear",
                                                 align_corners=False)
            return self.head(features)

    return Coarse()


def kld(prediction, target, eps: float = 1e-7):
    """Mean over the batch of the original's KLD (dreyeve-dataset-and-protocol.md, section 4)."""
    p = prediction.flatten(1)
    q = target.flatten(1)
    p = p / (eps + p.sum(dim=1, keepdim=True))
    q = q / (eps + q.sum(dim=1, keepdim=True))
    return (q * (eps + q / (eps + p)).log()).sum(dim=1).mean()


def folder_bytes(folder: Path) -> int:
    return sum(p.stat().st_size for p in folder.rglob("*") if p.is_file())


def loader_memory() -> int:
    """Resident bytes of this process and its children."""
    import psutil

    me = psutil.Process()
    return me.memory_info().rss + sum(c.memory_info().rss for c in me.children(recursive=True))


def time_loader(dataset, *, workers: int, batch: int, batches: int, seed: int) -> dict:
    import torch
    from torch.utils.data import DataLoader, RandomSampler

    warm = 2
    # one epoch of random samples (drawn with replacement) covers the warm-up and the timed
    # batches, so the workers start once, before the timing
    sampler = RandomSampler(dataset, replacement=True, num_samples=(warm + batches) * batch,
                            generator=torch.Generator().manual_seed(seed))
    loader = DataLoader(dataset, batch_size=batch, sampler=sampler, num_workers=workers,
                        drop_last=True)
    delivered, memory, start = 0, 0, time.perf_counter()
    for batch_values in loader:
        if warm:
            warm -= 1
            start = time.perf_counter()
            continue
        assert batch_values["target_full"].shape[0] == batch
        delivered += 1
        if delivered % 8 == 0 or delivered == batches:
            memory = max(memory, loader_memory())
    elapsed = time.perf_counter() - start
    return {"clips_per_s": delivered * batch / elapsed, "resident_bytes": memory}


def time_training(dataset, *, width: float, batch: int, steps: int,
                  modalities: tuple[str, ...]) -> dict:
    """One training step of one COARSE branch per modality the loader serves (separate
    weights, outputs summed as the multi-branch model does, KLD on the cropped and the resized
    stream)."""
    import torch
    from torch.utils.data import DataLoader

    device = torch.device("cuda" if torch.cuda.is_available() else "cpu")
    values = next(iter(DataLoader(dataset, batch_size=batch, shuffle=False)))
    branches = torch.nn.ModuleDict({
        m: coarse_module(width, values[f"{m}_resized"].shape[1]) for m in modalities}).to(device)
    optimiser = torch.optim.Adam(branches.parameters(), lr=1e-4)
    inputs = {f"{m}_{s}": values[f"{m}_{s}"].to(device) for m in modalities
              for s in ("cropped", "resized")}
    target_cropped = values["target_cropped"].to(device)
    target_resized = values["target_resized"].to(device)

    def step() -> float:
        optimiser.zero_grad(set_to_none=True)
        cropped = sum(branches[m](inputs[f"{m}_cropped"]) for m in modalities)
        resized = sum(branches[m](inputs[f"{m}_resized"]) for m in modalities)
        loss = kld(torch.relu(cropped), target_cropped) + kld(torch.relu(resized),
                                                              target_resized)
        loss.backward()
        optimiser.step()
        return float(loss.detach())

    for _ in range(2):
        step()
    if device.type == "cuda":
        torch.cuda.synchronize()
    start = time.perf_counter()
    for _ in range(steps):
        step()
    if device.type == "cuda":
        torch.cuda.synchronize()
    elapsed = time.perf_counter() - start
    parameters = sum(p.numel() for p in branches.parameters())
    name = (torch.cuda.get_device_name() if device.type == "cuda"
            else f"{platform.machine()}, {os.cpu_count()} cores")
    return {"steps_per_s": steps / elapsed, "device": f"{device.type} ({name})",
            "parameters": parameters, "threads": torch.get_num_threads()}


def generate_world(root: Path, args: argparse.Namespace) -> None:
    subprocess.run([sys.executable, "-m", "dreyeve.synth", "--root", str(root), "--runs",
                    args.runs, "--frames", str(args.frames), "--scale", str(args.scale),
                    "--seed", str(args.seed), "--no-progress"], check=True)


def main(argv=None) -> int:
    args = parse_args(argv)
    scratch = tempfile.TemporaryDirectory(prefix="bench_clips_")
    scratch_dir = Path(scratch.name)
    # the cache folder must be set before dreyeve.paths is imported (spawned builders read it)
    os.environ["DREYEVE_DATA_DIR"] = str(Path(args.cache_dir).resolve() if args.cache_dir
                                         else scratch_dir / "data")
    from dataclasses import replace

    from dreyeve import data, paths
    from dreyeve.preprocess import clips

    if args.root:
        root = Path(args.root)
    else:
        root = scratch_dir / "world"
        t0 = time.perf_counter()
        generate_world(root, args)
        print(f"world: runs {args.runs}, {args.frames} frames, scale {args.scale}, generated in "
              f"{time.perf_counter() - t0:.1f} s")
    dataset = data.open_dataset(root)
    modalities = tuple(m for m in args.modalities.split(",") if m)
    spec = clips.ClipSpec(full_size=args.full, precrop_size=args.precrop,
                          stream_size=args.stream, modalities=modalities,
                          segmentation_source=args.segmentation, seed=args.seed)
    frames = sum(dataset.run(n).n_frames for n in dataset.runs)
    print(f"dataset {root}: {len(dataset.runs)} runs, {frames} frames of "
          f"{dataset.run(dataset.runs[0]).garmin_frame(0).shape[:2]} (height, width)")
    print(f"clips: length {spec.clip_length}, full {spec.full_size}, pre-crop "
          f"{spec.precrop_size}, stream {spec.stream_size} px; modalities "
          f"{', '.join(spec.modalities)}; segmentation {spec.segmentation_source}; "
          f"flow {spec.flow.method}/{spec.flow.dis_preset}")
    print(f"caches under {paths.DATA_DIR / 'cache' / clips.CLIP_CACHE_KIND}")

    print(f"\ncache build ({args.build_workers} process(es), {frames} frames):")
    built: tuple[str, ...] = ()
    total_build = 0.0
    for modality in spec.modalities:
        built = (*built, modality)
        t0 = time.perf_counter()
        clips.build_caches(dataset, replace(spec, modalities=built), workers=args.build_workers)
        elapsed = time.perf_counter() - t0
        total_build += elapsed
        label = f"{modality} + targets" if len(built) == 1 else modality
        print(f"  {label:16s} {elapsed:7.1f} s  {1000 * elapsed / frames:6.1f} ms/frame  -> "
              f"default world ({DEFAULT_WORLD_FRAMES} frames): "
              f"{elapsed / frames * DEFAULT_WORLD_FRAMES / 60:5.1f} min per process")
    t0 = time.perf_counter()
    train = clips.ClipDataset(dataset, "train", spec)
    statistics_s = time.perf_counter() - t0
    print(f"  statistics of the training runs (mean frame, flow channel means): "
          f"{statistics_s:.1f} s")
    stats = train.statistics
    for side in spec.sides:
        parts = []
        if side in stats.mean_frames:
            rgb = stats.mean_frames[side].reshape(-1, 3).mean(axis=0)
            parts.append(f"mean frame's average RGB ({', '.join(f'{v:.1f}' for v in rgb)})")
        if side in stats.flow_channel_means:
            flow_means = ", ".join(f"{v:.1f}" for v in stats.flow_channel_means[side])
            parts.append(f"flow channel means ({flow_means})")
        print(f"    {side} px (runs {list(stats.runs)}): {'; '.join(parts)}")
    caches = paths.DATA_DIR / "cache" / clips.CLIP_CACHE_KIND
    on_disk = folder_bytes(caches)
    per_frame = on_disk / frames
    print(f"caches on disk: {on_disk / 2**20:.1f} MiB ({per_frame / 1024:.1f} KiB per frame; "
          f"default world: {per_frame * DEFAULT_WORLD_FRAMES / 2**30:.2f} GiB)")
    print(f"training samples: {len(train)}")

    print(f"\nloader (batch {args.batch}, {args.batches} timed batches after 2 warm-up):")
    loader = {}
    for workers in (1, 2):
        loader[workers] = time_loader(train, workers=workers, batch=args.batch,
                                      batches=args.batches, seed=args.seed)
        print(f"  {workers} worker(s): {loader[workers]['clips_per_s']:8.1f} clips/s, resident "
              f"{loader[workers]['resident_bytes'] / 2**20:.0f} MiB (main process + workers)")

    training = time_training(train, width=args.width, batch=args.batch, steps=args.steps,
                             modalities=spec.modalities)
    consumed = training["steps_per_s"] * args.batch
    print(f"\ntraining step: COARSE stream built in this benchmark (dreyeve.models does not "
          f"exist yet),\n  one branch per modality served ({', '.join(spec.modalities)}), "
          f"width x{args.width} ({training['parameters']:,} parameters), outputs summed,\n"
          f"  on the cropped and resized streams, forward + backward + Adam, batch {args.batch}, "
          f"on {training['device']}, {training['threads']} torch threads:")
    print(f"  {training['steps_per_s']:.2f} steps/s = {consumed:.1f} clips/s consumed")
    for workers, result in loader.items():
        print(f"  loader with {workers} worker(s) / training: "
              f"{result['clips_per_s'] / consumed:.2f}x")
    print("\n(loader and training timed one after the other in this process, not overlapped; "
          "other work on the machine changes both)")
    scratch.cleanup()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
