"""Load a dataset with LeRobot's own `LeRobotDataset` and dump what its DataLoader yields.

Runs in LeRobot's virtualenv (lerobot_venv.sh), not the project's: it imports nothing of ours.

    python lerobot_loader.py DATASET OUT.npz [pyav|torchcodec]

Exit status 77 when the asked decoding backend is not installed.

OUT.npz holds every frame in dataset order, read through a torch DataLoader (batches of 16,
no shuffle): the numeric features, the camera frames as uint8 (N, H, W, 3), and the strings
LeRobot adds (`task`, `subtask`) as arrays of str. No network: HF_HUB_OFFLINE is set here.
"""

from __future__ import annotations

import importlib.util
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


UNAVAILABLE = 77


def backend_missing(backend: str) -> str | None:
    """Why `backend` cannot decode here, or None. torchcodec loads FFmpeg's shared libraries
    when imported, so it is imported, not just found."""
    if backend != "torchcodec":
        return None if importlib.util.find_spec("av") else "av is not installed"
    try:
        import torchcodec.decoders  # noqa: F401
    except Exception as err:  # ImportError, or RuntimeError when FFmpeg's libraries are absent
        return f"torchcodec cannot load: {err}"
    return None


def main(root: str, out: str, backend: str) -> None:
    missing = backend_missing(backend)
    if missing:
        print(missing, file=sys.stderr)
        raise SystemExit(UNAVAILABLE)
    register_torchvision_schemas()
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    dataset = LeRobotDataset("local/sce-export", root=root, video_backend=backend)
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
    main(sys.argv[1], sys.argv[2], sys.argv[3] if len(sys.argv) > 3 else "pyav")
