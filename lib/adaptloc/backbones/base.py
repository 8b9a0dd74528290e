"""The interface every learned backbone implements.

A backbone splits its network at the layer adaptation trains: `trunk` is the frozen part
(run once per image under no_grad and reusable across training steps), `head` the
trainable part on top of it. `head` returns a `DenseOutput`; `detect` turns it into
keypoints and `sample` reads descriptors and detection scores at pixel positions with
exactly the interpolation the extractor uses, so that training and extraction agree.
"""
from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch
from torch import nn


@dataclass
class DenseOutput:
    """Dense maps of one batch.

    descriptors: B×D×h×w, L2-normalised along D, at `Backbone.stride`.
    scores:      B×1×H'×W' soft detection scores (differentiable), at the backbone's own
                 score resolution; read them with `Backbone.sample`.
    input_size:  (W, H) of the network input in pixels, for mapping positions.
    extras:      backbone-specific maps detection needs (e.g. XFeat's keypoint logits).
    """

    descriptors: torch.Tensor
    scores: torch.Tensor
    input_size: tuple[int, int]
    extras: dict[str, Any] = field(default_factory=dict)


@dataclass
class Features:
    """Sparse features of one image in original-image pixel coordinates (numpy, hloc layout
    once transposed: descriptors are stored D×N on disk)."""

    keypoints: np.ndarray  # N×2 float32 (x, y)
    descriptors: np.ndarray  # N×D float32, L2-normalised
    scores: np.ndarray  # N float32
    image_size: tuple[int, int]  # (w, h)


class Backbone(nn.Module, ABC):
    name: str
    descriptor_dim: int
    stride: int  # of the dense descriptor map, in network-input pixels

    @abstractmethod
    def preprocess(self, image: np.ndarray) -> tuple[torch.Tensor, np.ndarray]:
        """H×W×3 uint8 RGB -> (1×C×H'×W' network input on the backbone's device,
        scale (sx, sy) that maps input pixels back to original pixels)."""

    @abstractmethod
    def trunk(self, x: torch.Tensor) -> Any:
        """The frozen part below the trainable layer; its output feeds `head`."""

    @abstractmethod
    def head(self, trunk_out: Any) -> DenseOutput:
        """The trainable part: dense descriptors and soft detection scores."""

    @abstractmethod
    def detect(self, dense: DenseOutput, max_keypoints: int) -> list[tuple[torch.Tensor, torch.Tensor]]:
        """Keypoints (N×2, network-input pixels) and scores (N) per batch element."""

    @abstractmethod
    def sample(self, dense: DenseOutput, keypoints: torch.Tensor, batch_index: int = 0) -> tuple[torch.Tensor, torch.Tensor]:
        """Descriptors (N×D, L2-normalised) and detection scores (N) at N×2 positions in
        network-input pixels, with the extractor's own interpolation; differentiable."""

    @abstractmethod
    def grid_positions(self, dense: DenseOutput) -> torch.Tensor:
        """(h·w)×2 network-input pixels (x, y) of the cells of `dense.descriptors` (h×w),
        row-major as the map flattens, in the convention of `sample`: the candidates of
        hardest-negative mining."""

    def negative_descriptors(self, dense: DenseOutput, index: torch.Tensor, batch_index: int = 0) -> torch.Tensor:
        """Descriptors (len(index)×D) of the cells `index` of `dense.descriptors` (row-major,
        as `grid_positions`), with gradient: the chosen hardest negatives. A backbone whose
        dense maps carry no gradient (DISK's sparse head) re-evaluates them here."""
        d = dense.descriptors[batch_index]
        return d.reshape(d.shape[0], -1).T.index_select(0, index)

    @abstractmethod
    def trainable_module(self) -> nn.Module:
        """The named part adaptation updates (everything else stays frozen)."""

    def trainable_parameters(self) -> list[nn.Parameter]:
        return list(self.trainable_module().parameters())

    @property
    def device(self) -> torch.device:
        return next(self.parameters()).device

    def dense(self, x: torch.Tensor) -> DenseOutput:
        with torch.no_grad():
            t = self.trunk(x)
        return self.head(t)

    @torch.inference_mode()
    def extract(self, image: np.ndarray, max_keypoints: int) -> Features:
        """Detect and describe one image; positions in original-image pixels."""
        x, scale = self.preprocess(image)
        dense = self.head(self.trunk(x))
        keypoints, scores = self.detect(dense, max_keypoints)[0]
        descriptors, _ = self.sample(dense, keypoints)
        h, w = image.shape[:2]
        return Features(
            keypoints=(keypoints.cpu().numpy() * scale).astype(np.float32),
            descriptors=descriptors.cpu().numpy().astype(np.float32),
            scores=scores.cpu().numpy().astype(np.float32),
            image_size=(w, h),
        )


def resolve_device(device: str) -> torch.device:
    """'auto' picks CUDA when present, else CPU (noted in what this process writes:
    adaptloc.provenance)."""
    from ..provenance import note_device

    resolved = torch.device("cuda" if torch.cuda.is_available() else "cpu") if device == "auto" else torch.device(device)
    note_device(resolved)
    return resolved
