"""Methods resolved in one place from the validated config.

A trained method is a `MethodSpec`: its loss weights (numbers or 'auto'), its training
options (the shared `training` section, then the backbone's lr / steps / seed, then the
method's own overrides: everything in its entry but `losses`), and the name of the loss
statistics its 'auto' weights are computed from. The rules pass a spec to the adaptation
stage as one plain dict (`asdict`): Snakemake compares only plain parameters to decide
what to rerun, so a changed weight reruns exactly that method's chain.
"""
from __future__ import annotations

import json
from dataclasses import asdict, dataclass

BACKBONE_SECTIONS = ("xfeat", "d2net", "disk")
# What the loss statistics do not depend on: they are measured once under the starting
# network, on the training images, with the backbone's own seed.
NOT_IN_STATISTICS = ("lr", "steps", "seed", "val_every", "patience", "select_by", "weighting", "match_threshold")


@dataclass(frozen=True)
class MethodSpec:
    name: str
    weights: dict  # loss -> weight, a number or 'auto'
    training: dict  # resolved training options
    statistics: str | None  # name of the loss statistics file read for 'auto' weights; None: no 'auto' weight

    @property
    def shots(self) -> int | None:
        """Training images per condition, when the method trains on a subset."""
        return self.training.get("shots")

    @classmethod
    def from_param(cls, param: "MethodSpec | dict") -> "MethodSpec":
        return param if isinstance(param, cls) else cls(**param)

    def param(self) -> dict:
        return asdict(self)


def needs_statistics(weights: dict) -> bool:
    """'auto' weights are computed from the losses' statistics under the starting network."""
    return "auto" in weights.values()


def training_options(training: dict, backbone: str, method: dict | None, split_seed: int) -> dict:
    opts = {k: v for k, v in training.items() if k not in BACKBONE_SECTIONS} | training[backbone]
    opts |= {k: v for k, v in (method or {}).items() if k != "losses"}
    if "shots" in opts:
        # The subset of training images is drawn with the split's seed: the same for every training seed.
        opts["shots_seed"] = split_seed
    return opts


def statistics_options(training: dict, backbone: str, method: dict | None, split_seed: int) -> dict:
    opts = training_options(training, backbone, method, split_seed)
    return {k: v for k, v in opts.items() if k not in NOT_IN_STATISTICS} | {"seed": training[backbone]["seed"]}


def statistics_groups(training: dict, backbone: str, methods: dict[str, dict], split_seed: int) -> dict[str, str]:
    """Method with 'auto' weights -> name of its loss statistics: the first method (in
    config order) whose statistics options are the same, so methods that differ only in
    what the statistics do not depend on (seed, steps, weighting, ...) share one file."""
    first, out = {}, {}
    for name, method in methods.items():
        if needs_statistics(method.get("losses") or {}):
            key = json.dumps(statistics_options(training, backbone, method, split_seed), sort_keys=True)
            out[name] = first.setdefault(key, name)
    return out


def method_specs(training: dict, backbone: str, methods: dict[str, dict], split_seed: int) -> dict[str, MethodSpec]:
    """Every trained method (one with losses) of a dataset as a MethodSpec."""
    groups = statistics_groups(training, backbone, methods, split_seed)
    return {name: MethodSpec(name, dict(m["losses"]), training_options(training, backbone, m, split_seed), groups.get(name))
            for name, m in methods.items() if m.get("losses")}


def statistics_specs(training: dict, backbone: str, methods: dict[str, dict], split_seed: int) -> dict[str, dict]:
    """Name of each loss statistics file -> the options it is measured with."""
    groups = statistics_groups(training, backbone, methods, split_seed)
    return {g: statistics_options(training, backbone, methods[g], split_seed) for g in dict.fromkeys(groups.values())}
