"""DISK on this machine: extraction against kornia's own forward, its FLOPs, and the training
step against its floor; writes benchmarks/disk.md.

- extraction: our `disk` extractor (trunk, the heatmap channel of the last convolution,
  the descriptors at the keypoints only) against `kornia.feature.DISK.forward` on the same
  input, interleaved in the same process; the keypoints of both are compared. Every time
  is the fastest of its repeats (`timed`).
- FLOPs: torch's FlopCounterMode on both.
- training: one step of `ours` (all four losses, batch 10 pairs on 10 target images, 512
  correspondences each, Adam), the trunks cached as the pipeline does, on one thread as
  the adaptation rules run. Its floor is the
  step's counted FLOPs (forward and backward) over this machine's rates: convolutions (the
  dense heatmap, the negatives' grid) at the 3×3-conv rate, everything else (the sparse
  head's products, the hardest-negative search, the losses) at the sgemm rate. Beside it,
  what the dense head would cost: the 80 -> 129 5×5 convolution over every pixel, forward
  and backward, for one target (measured) and for the batch (× 10).
  The backbone's part of the step is timed alone too (the rest is the losses themselves,
  the same for every backbone).
- LightGlue: one pair of max_keypoints features, for the query-matching estimate.

Images are skimage's photographs resized to --size (no demo results needed).

    python benchmarks/disk.py                 # 320×240
    python benchmarks/disk.py --size 640x480 --output benchmarks/disk_640x480.md
"""
import argparse
import os
import platform
import time
from pathlib import Path

from adaptloc.config import load_config  # noqa: I001
from adaptloc.reproducibility import run_under

run_under(load_config()["cpu_isa"])  # the pipeline's CPU controls (restarts the process), before numpy and torch load

import numpy as np
import torch

from adaptloc.methods import training_options
from stages import peak_mb, rates

HERE = Path(__file__).resolve().parent
THREADS = 2
PHOTOS = ("astronaut", "coffee", "chelsea", "rocket", "immunohistochemistry", "hubble_deep_field", "retina", "cat",
          "camera", "brick")  # bundled with scikit-image (no download)


def timed(fn, repeat: int) -> float:
    """Fastest of `repeat` calls after one warm-up: on a machine shared with other jobs the
    fastest is the least disturbed (the median moved 2-6× between runs here)."""
    fn()
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times)


def photos(size: tuple[int, int], n: int) -> list[np.ndarray]:
    import cv2
    import skimage.data

    out = []
    for name in PHOTOS[:n]:
        im = getattr(skimage.data, name)()
        im = np.repeat(im[:, :, None], 3, 2) if im.ndim == 2 else im[:, :, :3]
        out.append(np.ascontiguousarray(cv2.resize(im, size, interpolation=cv2.INTER_AREA)))
    return out


def flop_split(fn) -> tuple[float, float]:
    """(convolution FLOPs, other FLOPs) of fn()."""
    from torch.utils.flop_counter import FlopCounterMode

    with FlopCounterMode(display=False) as counter:
        fn()
    ops = counter.get_flop_counts().get("Global", {})
    conv = sum(v for k, v in ops.items() if "convolution" in str(k))
    return float(conv), float(counter.get_total_flops() - conv)


def extraction(backbone, options, ims, repeat: int) -> dict:
    from kornia.feature import DISK

    from adaptloc.backbones.disk import DISK_WEIGHTS, package_weights

    kornia_disk = DISK()
    kornia_disk.load_state_dict(torch.load(package_weights(DISK_WEIGHTS), map_location="cpu", weights_only=True)["extractor"])
    kornia_disk.eval()
    n, ws, thr = options["max_keypoints"], options["window_size"], options["score_threshold"]

    def ref(x):
        with torch.inference_mode():
            return kornia_disk(x, n=n, window_size=ws, score_threshold=thr, pad_if_not_divisible=True)[0]

    inputs = [backbone.preprocess(im)[0] for im in ims]
    same = all(np.array_equal(backbone.extract(im, n).keypoints, ref(x).keypoints.numpy()) for im, x in zip(ims, inputs))
    t_ours, t_ref = [], []
    for _ in range(repeat):
        for im, x in zip(ims, inputs):  # interleaved: both see the same machine state
            t = time.perf_counter()
            backbone.extract(im, n)
            t_ours.append(time.perf_counter() - t)
            t = time.perf_counter()
            ref(x)
            t_ref.append(time.perf_counter() - t)
    with torch.inference_mode():
        ours_flops = sum(flop_split(lambda: backbone.extract(ims[0], n)))
        ref_flops = sum(flop_split(lambda: ref(inputs[0])))
    return dict(ours_s=min(t_ours), kornia_s=min(t_ref), ours_gflop=ours_flops / 1e9,
                kornia_gflop=ref_flops / 1e9, same_keypoints=same, keypoints=len(backbone.extract(ims[0], n).keypoints))


def training(backbone, options, ims, steps: int) -> dict:
    from types import SimpleNamespace

    from adaptloc.losses import LOSSES
    from adaptloc.training import Pair, TrainingOptions, batch_losses

    config = load_config()
    opts = TrainingOptions.from_options(training_options(config["training"], "disk", {}, 0), options["max_keypoints"])
    t = time.perf_counter()
    cache = SimpleNamespace(trunks={})
    with torch.no_grad():
        for i, im in enumerate(ims):
            cache.trunks[f"t{i}"] = backbone.trunk(backbone.preprocess(im)[0])
    cache_s = (time.perf_counter() - t) / len(ims)
    W, H = next(iter(cache.trunks.values())).size
    g = torch.Generator().manual_seed(0)
    n, k = opts.max_correspondences, 2048
    batch = []
    for name in cache.trunks:
        ref_desc = torch.nn.functional.normalize(torch.randn(k, 128, generator=g), dim=1)
        ref_xy = torch.rand(k, 2, generator=g) * torch.tensor([W - 1.0, H - 1.0])
        index = torch.randperm(k, generator=g)[:n]
        batch.append(Pair(name, ref_desc[index], torch.rand(n, generator=g) + 0.5, ref_xy[index],
                          torch.rand(n, 2, generator=g) * torch.tensor([W - 1.0, H - 1.0]),
                          torch.randint(0, 64, (n,), generator=g), ref_desc, ref_xy, index))
    optimizer = torch.optim.Adam(backbone.trainable_parameters(), lr=1e-4)
    generator = torch.Generator().manual_seed(0)

    def step():
        losses = batch_losses(backbone, batch, cache, opts, set(LOSSES), generator)
        optimizer.zero_grad()
        sum(losses.values()).backward()
        optimizer.step()

    s = timed(step, steps)
    conv, other = flop_split(step)

    def head_only():
        """The backbone's part of a step: what batch_losses asks of it, without the losses."""
        total = 0
        for p in batch:
            d = backbone.head(cache.trunks[p.target])
            with torch.no_grad():
                det, _ = backbone.detect(d, opts.detections)[0]
            negatives = torch.randint(0, len(backbone.grid_positions(d)), (n,), generator=g)
            total = total + backbone.sample(d, p.tgt_xy)[0].sum() + backbone.sample(d, det)[0].sum() \
                + backbone.negative_descriptors(d, negatives).sum() + d.descriptors.sum()
        total.backward()

    head_s = timed(head_only, steps)
    # The dense head: the whole convolution with gradient, for one target.
    conv_layer = backbone.last_conv
    features = next(iter(cache.trunks.values())).features.permute(0, 3, 1, 2)

    def dense():
        out = torch.nn.functional.conv2d(features, conv_layer.weight, conv_layer.bias)
        out.square().mean().backward()

    dense_s = timed(dense, 2)
    dense_flops = sum(flop_split(dense))
    backbone.zero_grad()
    return dict(step_s=s, head_s=head_s, conv_gflop=conv / 1e9, other_gflop=other / 1e9, cache_s=cache_s, targets=len(batch),
                dense_target_s=dense_s, dense_target_gflop=dense_flops / 1e9,
                trunk_mb=features.numel() * 4 / 2**20)


def lightglue_pair(backbone, options, ims) -> float:
    from adaptloc.matching import build_lightglue, lightglue_matches

    model = build_lightglue("cpu")
    f0, f1 = (backbone.extract(im, options["max_keypoints"]) for im in ims[:2])
    args = [torch.from_numpy(f0.keypoints), torch.from_numpy(f0.descriptors), f0.image_size,
            torch.from_numpy(f1.keypoints), torch.from_numpy(f1.descriptors), f1.image_size]
    return timed(lambda: lightglue_matches(model, *args), 3), min(len(f0.keypoints), len(f1.keypoints))


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--size", default="320x240", help="W x H of the images")
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--steps", type=int, default=4)
    parser.add_argument("--output", type=Path, default=HERE / "disk.md")
    args = parser.parse_args()
    torch.set_num_threads(THREADS)
    size = tuple(int(v) for v in args.size.lower().split("x"))
    from adaptloc.backbones import build_backbone

    options = load_config()["backbones"]["disk"]
    backbone = build_backbone("disk", options, "cpu")
    rate = rates()
    ims = photos(size, 10)
    e = extraction(backbone, options, ims[:4], args.repeat)
    lg_s, lg_n = lightglue_pair(backbone, options, ims)
    torch.set_num_threads(1)  # as the adaptation rules run (bitwise reproducible training)
    rate1 = rates()
    t = training(backbone, options, ims, args.steps)
    floor_e = e["ours_gflop"] / rate["conv_gflops"]
    floor_t = t["conv_gflop"] / rate1["conv_gflops"] + t["other_gflop"] / rate1["sgemm_gflops"]
    dense_batch = t["dense_target_s"] * t["targets"]
    load = os.getloadavg()[0]
    machine = (f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, torch "
               f"{torch.__version__}, {time.strftime('%Y-%m-%d')}, load average {load:.1f} at the end (other jobs)")
    rows = [
        ("machine", "sgemm 2048² / 3×3 conv, 2 threads", f"{rate['sgemm_gflops']:.0f} / {rate['conv_gflops']:.0f} GFLOP/s", "extraction, matching"),
        ("machine", "the same, 1 thread", f"{rate1['sgemm_gflops']:.0f} / {rate1['conv_gflops']:.0f} GFLOP/s", "training (its rules run on 1 thread)"),
        ("extraction", f"ours ({e['keypoints']} keypoints)", f"{e['ours_s']:.3f} s/image", f"{e['ours_gflop']:.1f} GFLOP; floor {floor_e:.3f} s ({e['ours_s'] / floor_e:.2f}× floor)"),
        ("extraction", "kornia DISK.forward, same input", f"{e['kornia_s']:.3f} s/image", f"{e['kornia_gflop']:.1f} GFLOP"),
        ("extraction", "ours / kornia", f"{e['ours_s'] / e['kornia_s']:.2f}", f"same keypoints: {e['same_keypoints']}; FLOPs {e['ours_gflop'] / e['kornia_gflop']:.2f}×"),
        ("training", "trunk, once per training image", f"{t['cache_s']:.3f} s/image", f"cached: {t['trunk_mb']:.0f} MB/image"),
        ("training", f"step of ours, {t['targets']} targets, batch 10", f"{t['step_s']:.3f} s/step",
         f"{t['conv_gflop']:.1f} GFLOP conv + {t['other_gflop']:.1f} GFLOP other; floor {floor_t:.3f} s ({t['step_s'] / floor_t:.2f}× floor)"),
        ("training", "of which the backbone's part", f"{t['head_s']:.3f} s/step",
         "heatmap, negatives' grid, detection, sparse head at correspondences, detections and negatives, backward"),
        ("training", "dense head instead (whole conv, fwd+bwd)", f"{dense_batch:.2f} s/step",
         f"{t['dense_target_s']:.3f} s and {t['dense_target_gflop']:.1f} GFLOP per target, measured on one, × {t['targets']}"),
        ("matching", f"LightGlue, one pair of {lg_n} keypoints", f"{lg_s:.3f} s/pair", "kornia, CPU, no pruning"),
    ]
    table = "\n".join(f"| {a} | {b} | {c} | {d} |" for a, b, c, d in rows)
    text = (f"# DISK benchmark ({size[0]}×{size[1]})\n\n`python benchmarks/disk.py --size {args.size}` on {machine}. "
            "What each row measures: the docstring of benchmarks/disk.py.\n\n"
            "| stage | case | value | notes |\n| --- | --- | --- | --- |\n" + table + "\n")
    print(text)
    args.output.write_text(text)
    print(f"peak {peak_mb():.0f} MB -> {args.output}")


if __name__ == "__main__":
    main()
