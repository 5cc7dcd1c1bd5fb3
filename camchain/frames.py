"""What enters the localiser: one image per node camera (`Frame`), and, kept apart,
the ground truth a simulator knows (`ChainTruth`), used only to score an estimate."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from camchain.camera import CameraModel
from camchain.errors import ConfigError


@dataclass(frozen=True)
class Frame:
    """One image from one node's camera.

    Parameters
    ----------
    node_id : the node whose camera took it
    image_rgb : (H, W, 3) uint8, RGB order
    camera : the camera model the image was taken with (calibrated, in water)
    timestamp_s : capture time
    """

    node_id: int
    image_rgb: np.ndarray
    camera: CameraModel
    timestamp_s: float = 0.0

    def __post_init__(self) -> None:
        img = self.image_rgb
        if img.ndim != 3 or img.shape[2] != 3 or img.dtype != np.uint8:
            raise ConfigError(
                f"frame of node {self.node_id}: image must be (H, W, 3) uint8, "
                f"got {img.shape} {img.dtype}"
            )
        if img.shape[:2] != (self.camera.height, self.camera.width):
            raise ConfigError(
                f"frame of node {self.node_id}: image is {img.shape[1]}x{img.shape[0]} "
                f"but the camera model is {self.camera.width}x{self.camera.height}"
            )


@dataclass(frozen=True)
class ChainTruth:
    """Ground truth of a simulated chain: never passed to the localiser.

    Parameters
    ----------
    world_from_node : (N, 4, 4) float, metres
    arc_lengths_m : (N,) float
    """

    world_from_node: np.ndarray
    arc_lengths_m: np.ndarray

    def __post_init__(self) -> None:
        poses = np.asarray(self.world_from_node, dtype=float)
        if poses.ndim != 3 or poses.shape[1:] != (4, 4):
            raise ConfigError(f"world_from_node must be (N, 4, 4), got {poses.shape}")
        object.__setattr__(self, "world_from_node", poses)
        object.__setattr__(self, "arc_lengths_m", np.asarray(self.arc_lengths_m, dtype=float))
