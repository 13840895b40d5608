"""Benchmark of the convolutions' memory layout in the models (run on demand).

    .venv/bin/python benchmarks/bench_layout.py [--threads 2] [--repeats 8]

The C3D encoder and the REFINE stack turn their inputs to channels-last
(:func:`dreyeve.models.layers.channels_last`); before, they ran on contiguous (B, C, T, H, W)
tensors. This script measures both layouts in the same run, on random tensors of the clip
loader's shapes at the ``default`` profile's sizes (width 0.125, 32 px streams, 64 px output):

* a training step (forward, KLD, backward, Adam) of an RGB branch and of a segmentation branch
  (19 class channels), batch 8, as notebook 07's branch training;
* a fine-tuning step of the multi-branch model, batch 4;
* ``predict`` of the multi-branch model, batch 32, as the evaluation;
* a training step of the RMDN-like model with 8 and with 2 sequences of 4 clips (notebook 08's
  setting before and after ``rmdn_batch_size``).

Each figure is the best of ``--repeats`` timed calls after two warm-up calls; the ratios printed
last are contiguous / channels-last. The models' weights are the same in both layouts and the
maps agree to float32 rounding (the largest relative difference is printed).
"""

from __future__ import annotations

import argparse
import platform

import torch
from timing import best_time

from dreyeve.competitors import rmdn
from dreyeve.models import create_branch, create_multibranch, layers

WIDTH, STREAM, FULL, CLASSES = 0.125, 32, 64, 19
INPUT_SCALE = 1 / 128


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--threads", type=int, default=2, help="torch threads")
    p.add_argument("--repeats", type=int, default=8, help="timed calls per figure (best kept)")
    return p.parse_args(argv)


def clip_batch(batch: int, generator: torch.Generator) -> dict[str, torch.Tensor]:
    """Random tensors with the clip loader's keys and shapes (every modality)."""
    out: dict[str, torch.Tensor] = {}
    for modality, channels in (("rgb", 3), ("flow", 3), ("seg", CLASSES)):
        for stream in ("resized", "cropped"):
            out[f"{modality}_{stream}"] = torch.rand(batch, channels, 16, STREAM, STREAM,
                                                     generator=generator)
        out[f"{modality}_last"] = torch.rand(batch, channels, 1, FULL, FULL, generator=generator)
    for name, side in (("resized", STREAM), ("cropped", STREAM), ("full", FULL)):
        target = torch.rand(batch, 1, side, side, generator=generator)
        out[f"target_{name}"] = target / target.sum(dim=(-2, -1), keepdim=True)
    return out


def sequence_batch(sequences: int, steps: int, generator: torch.Generator
                   ) -> dict[str, torch.Tensor]:
    """Random RMDN inputs: (S, K, 3, 16, s, s) clips and (S, K, 1, F, F) targets."""
    target = torch.rand(sequences, steps, 1, FULL, FULL, generator=generator)
    target = target / target.sum(dim=(-2, -1), keepdim=True)
    return {"rgb_sequence": torch.rand(sequences, steps, 3, 16, STREAM, STREAM,
                                       generator=generator),
            "target_sequence": target, "target_full": target[:, -1]}


def training_step(model: torch.nn.Module, batch: dict, lr: float):
    optimiser = torch.optim.Adam(model.parameters(), lr)

    def step():
        outputs = model(batch)
        loss = model.loss(outputs, batch)
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
    return step


def cases(generator: torch.Generator):
    """(label, make(): a callable timed, and a callable giving maps to compare)."""
    b8, b4, b32 = (clip_batch(n, generator) for n in (8, 4, 32))

    def branch(modality):
        def make():
            torch.manual_seed(0)
            return training_step(create_branch(modality=modality, preset="paper", width=WIDTH,
                                               input_scale=INPUT_SCALE), b8, 1e-3)
        return make

    def finetune():
        torch.manual_seed(0)
        return training_step(create_multibranch(preset="paper", width=WIDTH,
                                                input_scale=INPUT_SCALE), b4, 1e-4)

    def predict():
        torch.manual_seed(0)
        model = create_multibranch(preset="paper", width=WIDTH, input_scale=INPUT_SCALE).eval()

        def run():
            with torch.inference_mode():
                return model.predict(b32)
        return run

    def rmdn_step(sequences):
        batch = sequence_batch(sequences, 4, generator)

        def make():
            torch.manual_seed(0)
            return training_step(rmdn.create_rmdn(preset="paper", width=WIDTH, full_size=FULL,
                                                  input_scale=INPUT_SCALE), batch, 1e-3)
        return make

    return [("branch rgb, train step, batch 8", branch("rgb")),
            ("branch seg, train step, batch 8", branch("seg")),
            ("multi-branch fine-tune step, batch 4", finetune),
            ("multi-branch predict, batch 32", predict),
            ("RMDN-like train step, 8 x 4 clips", rmdn_step(8)),
            ("RMDN-like train step, 2 x 4 clips", rmdn_step(2))]


def main(argv=None) -> None:
    args = parse_args(argv)
    torch.set_num_threads(args.threads)
    print(f"{platform.processor() or platform.machine()}, torch {torch.__version__}, "
          f"{args.threads} threads, best of {args.repeats}")
    channels_last = layers.channels_last
    contiguous = lambda x: x.contiguous()  # noqa: E731  (the previous layout)
    rows = []
    for label, make in cases(torch.Generator().manual_seed(0)):
        figures = {}
        for name, layout in (("contiguous", contiguous), ("channels-last", channels_last)):
            layers.channels_last = layout
            fn = make()
            fn(), fn()
            figures[name] = best_time(fn, args.repeats) * 1000
        layers.channels_last = channels_last
        rows.append((label, figures["contiguous"], figures["channels-last"]))
        print(f"{label:40s} contiguous {figures['contiguous']:7.1f} ms   channels-last "
              f"{figures['channels-last']:7.1f} ms   ratio "
              f"{figures['contiguous'] / figures['channels-last']:.2f}x", flush=True)
    # the same maps either way (same weights, same inputs)
    torch.manual_seed(0)
    model = create_multibranch(preset="paper", width=WIDTH, input_scale=INPUT_SCALE).eval()
    batch = clip_batch(4, torch.Generator().manual_seed(1))
    with torch.inference_mode():
        layers.channels_last = contiguous
        before = model.predict(batch)
        layers.channels_last = channels_last
        after = model.predict(batch)
    print(f"multi-branch maps, largest relative difference between layouts: "
          f"{float(((before - after).abs() / before.abs().clamp_min(1e-12)).max()):.2e}")
    steps_8, steps_2 = rows[-2][2], rows[-1][2]
    print(f"RMDN-like, channels-last: a step of 2 sequences costs {steps_2 / steps_8:.2f} of a "
          f"step of 8")


if __name__ == "__main__":
    main()
