"""How many training correspondences are wrong because their point is hidden in the target?

On the synthetic dataset the exact depth maps say it: a correspondence is occluded when
its 3D point, seen from the target's ground-truth pose, lies more than `--margin` behind
the depth map at its projection. Correspondences are rebuilt from a run's results (the
learned map, the reference features, the kept training and validation images, at their
ground-truth poses so that pose errors do not mix in) for each value of
`correspondences.occlusion_neighbourhood`, with the other options from config.yaml.

    python benchmarks/label_noise.py --results results/demo --root datasets/demo --neighbourhood 0 1 2
"""
from adaptloc.config import load_config  # noqa: I001
from adaptloc.reproducibility import run_under

run_under(load_config()["cpu_isa"])  # the pipeline's CPU controls (restarts the process), before numpy and torch load

import numpy as np  # noqa: I001  (before pycolmap: pycolmap must not load its own libraries first)

import argparse
from pathlib import Path

from adaptloc.correspondences import build_correspondences, project
from adaptloc.datasets import load_dataset
from adaptloc.registration import read_registrations
from adaptloc.vocabulary import read_vocabulary

HERE = Path(__file__).resolve().parent


def occluded_share(pairs, dataset, root: Path, model_xyz: dict, margin: float) -> tuple[int, float]:
    """(correspondences, share occluded by the exact depth maps)."""
    total = hidden = 0
    for p in pairs:
        view = dataset.view(p.target)
        depth = np.load(root / "depth" / Path(p.target).with_suffix(".npy"))
        xyz = np.stack([model_xyz[int(i)] for i in p.point3D_id])
        uv, z = project(view.camera, view.pose, xyz)
        px = np.clip(np.round(uv).astype(int), 0, [depth.shape[1] - 1, depth.shape[0] - 1])
        d = depth[px[:, 1], px[:, 0]]
        hidden += int(np.sum((d > 0) & (z > d * (1 + margin))))
        total += len(z)
    return total, hidden / max(total, 1)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--results", type=Path, default=Path("results/demo"))
    ap.add_argument("--root", type=Path, default=Path("datasets/demo"))
    ap.add_argument("--condition", default="night")
    ap.add_argument("--backbone", default="xfeat")
    ap.add_argument("--margin", type=float, default=0.05, help="relative depth margin of the exact test")
    ap.add_argument("--neighbourhood", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--tolerance", type=float, nargs="+", help="occlusion_tolerance values (default: config.yaml's)")
    args = ap.parse_args()

    import pycolmap

    config = load_config()
    dataset = load_dataset("demo", "synthetic", args.root, [args.condition])
    kept = [r for r in read_registrations(args.results / "registration" / f"{args.condition}.h5") if r.kept]
    targets = [(r.name, r.split, dataset.view(r.name).camera, dataset.view(r.name).pose) for r in kept]
    model = args.results / "sfm" / args.backbone
    xyz = {i: p.xyz for i, p in pycolmap.Reconstruction(str(model)).points3D.items()}
    vocabulary = read_vocabulary(args.results / "vocabulary" / f"{args.backbone}.h5")
    print(f"{len(targets)} kept images at their ground-truth poses; occluded = more than {args.margin:.0%} behind the depth map")
    print("| occlusion_neighbourhood | occlusion_tolerance | correspondences | occluded |\n| --- | --- | --- | --- |")
    for k in args.neighbourhood:
        for tolerance in args.tolerance or [config["correspondences"]["occlusion_tolerance"]]:
            options = config["correspondences"] | {"occlusion_neighbourhood": k, "occlusion_tolerance": tolerance}
            pairs = build_correspondences(targets, model, {v.name: v.pose for v in dataset.references},
                                          args.results / "features" / f"{args.backbone}-db.h5", vocabulary, **options)
            n, share = occluded_share(pairs, dataset, args.root, xyz, args.margin)
            print(f"| {k} | {tolerance:g} | {n} | {100 * share:.2f} % |")


if __name__ == "__main__":
    main()
