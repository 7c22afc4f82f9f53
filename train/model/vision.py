"""The vision encoder: a small CNN per camera, trained from scratch, with spatial soft-argmax.

Spatial soft-argmax turns each feature map into the image coordinates where it fires, which is
what a manipulation policy needs from a picture (where the gripper and the objects are).
"""

from __future__ import annotations

import torch
from torch import nn


class SpatialSoftmax(nn.Module):
    """(B, C, H, W) feature maps -> (B, 2C) expected x and y of each map, in [-1, 1]."""

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        """(B, C, H, W) -> (B, 2C): the expected x of every map, then y."""
        batch, channels, height, width = features.shape
        weights = torch.softmax(features.flatten(2), dim=-1).view(batch, channels, height, width)
        ys = torch.linspace(-1.0, 1.0, height, device=features.device, dtype=features.dtype)
        xs = torch.linspace(-1.0, 1.0, width, device=features.device, dtype=features.dtype)
        x = (weights.sum(dim=2) * xs).sum(dim=-1)
        y = (weights.sum(dim=3) * ys).sum(dim=-1)
        return torch.cat([x, y], dim=-1)


def _block(cin: int, cout: int, stride: int) -> nn.Sequential:
    # GroupNorm, not BatchNorm: statistics must not depend on the batch split across DDP ranks.
    return nn.Sequential(
        nn.Conv2d(cin, cout, 3, stride=stride, padding=1),
        nn.GroupNorm(4, cout),
        nn.GELU(),
    )


class CameraCNN(nn.Module):
    """The convolutional encoder of one camera, ending in spatial-softmax keypoints."""

    def __init__(self, channels: int) -> None:
        super().__init__()
        self.net = nn.Sequential(
            # Downsample early: on a CPU the full-resolution convolutions dominate a step.
            _block(3, channels, 2),
            _block(channels, channels, 2),
            _block(channels, channels, 1),
            nn.Conv2d(channels, channels, 3, padding=1),
        )
        self.keypoints = SpatialSoftmax()

    def forward(self, image: torch.Tensor) -> torch.Tensor:
        """image (B, 3, S, S) in [0, 1] -> keypoints (B, 2 * channels)."""
        return self.keypoints(self.net(image))


class VisionEncoder(nn.Module):
    """Images (B, cameras, 3, S, S) in [0, 1] -> one feature (B, hidden)."""

    def __init__(self, cameras: int, channels: int, hidden: int) -> None:
        super().__init__()
        self.cameras = nn.ModuleList(CameraCNN(channels) for _ in range(cameras))
        self.project = nn.Linear(2 * channels * cameras, hidden)

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        """images (B, cameras, 3, S, S) -> (B, hidden): every camera's
        keypoints, concatenated and projected."""
        keypoints = [cnn(images[:, i]) for i, cnn in enumerate(self.cameras)]
        return self.project(torch.cat(keypoints, dim=-1))
