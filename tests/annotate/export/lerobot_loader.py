"""Load a dataset with LeRobot's own `LeRobotDataset` and dump what its DataLoader yields.

Runs in LeRobot's virtualenv (lerobot_venv.sh), not the project's: it imports nothing of ours.

    python lerobot_loader.py DATASET OUT.npz

OUT.npz holds every frame in dataset order, read through a torch DataLoader (batches of 16,
no shuffle): the numeric features, the camera frames as uint8 (N, H, W, 3), and the strings
LeRobot adds (`task`, `subtask`) as arrays of str. No network: HF_HUB_OFFLINE is set here.
"""

from __future__ import annotations

import os
import subprocess
import sys

os.environ["HF_HUB_OFFLINE"] = "1"
os.environ["HF_DATASETS_OFFLINE"] = "1"

import numpy as np
import torch


def register_torchvision_schemas() -> None:
    """torchvision built for another torch fails on import ("operator torchvision::nms does
    not exist"); declaring the two op schemas it checks for lets the import finish. The
    dataset code calls no torchvision op."""
    probe = subprocess.run([sys.executable, "-c", "import torchvision"], capture_output=True,
                           text=True, check=False)
    if probe.returncode == 0:
        return
    library = torch.library.Library("torchvision", "DEF")
    library.define("nms(Tensor dets, Tensor scores, float iou_threshold) -> Tensor")
    library.define("qnms(Tensor qdets, Tensor qscores, Tensor qzero_points, "
                   "float iou_threshold) -> Tensor")
    register_torchvision_schemas.library = library  # type: ignore[attr-defined]  # keep alive


def main(root: str, out: str) -> None:
    register_torchvision_schemas()
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    dataset = LeRobotDataset("local/sce-export", root=root, video_backend="pyav")
    loader = torch.utils.data.DataLoader(dataset, batch_size=16, shuffle=False, num_workers=0)
    columns: dict[str, list[np.ndarray]] = {}
    for batch in loader:
        for key, value in batch.items():
            if isinstance(value, torch.Tensor):
                array = value.numpy()
                if key in dataset.meta.camera_keys:  # (B, 3, H, W) float in [0, 1]
                    array = np.rint(array.transpose(0, 2, 3, 1) * 255).astype(np.uint8)
            else:
                array = np.array(value, dtype=str)
            columns.setdefault(key, []).append(array)
    np.savez(out, **{k: np.concatenate(v) for k, v in columns.items()},
             __fps=np.array(dataset.fps), __len=np.array(len(dataset)))


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
