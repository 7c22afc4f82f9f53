"""The inference API the evaluator uses: a stage checkpoint as a closed-loop policy.

`load_policy(RUN_DIR, stage).act(observation, task, instruction)` returns an action chunk in the
environment's units; `features(...)` exposes z, the decoder's hidden states and alpha for the
drift and alpha analyses (paper Sec. 4.4-4.5).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import cv2
import numpy as np
import torch

from contract.frames import decode_jpeg
from contract.run_dir import RunDir
from train.checkpoint import load_checkpoint
from train.errors import TrainError
from train.model import Features, SCEPolicy
from train.normalize import Normalizer
from train.registry import Registry
from train.trainer import restore_state

# The shards store JPEG frames (sce-annotate's default quality); the live camera image goes
# through the same compression so the policy sees what it was trained on.
JPEG_QUALITY = 90


class LoadedPolicy:
    """A trained policy with the conventions of `sim.Observation` (images top row first)."""

    def __init__(
        self,
        policy: SCEPolicy,
        normalizer: Normalizer,
        tasks: Registry,
        skill_names: dict[str, str],
        skills: Registry,
        device: torch.device,
        stage: int,
    ) -> None:
        self.policy = policy.eval()
        self.normalizer = normalizer
        self.tasks = tasks
        self.skills = skills
        self.skill_names = skill_names
        self.device = device
        self.stage = stage
        self.cameras: tuple[str, ...] = policy.spec.cameras
        self.image_size: int = policy.spec.image_size
        self.chunk: int = policy.spec.chunk
        # The shards' `observation.state` names: an evaluator observes the same (empty for
        # checkpoints older than the names, which all read the robot state).
        self.state_names: tuple[str, ...] = policy.spec.state_names
        self._rng = np.random.default_rng(0)

    def reset(self, seed: int = 0) -> None:
        """Start an episode: the sampler's noise is reproducible from `seed`."""
        self._rng = np.random.default_rng(seed)

    def _images(self, images: dict[str, np.ndarray]) -> torch.Tensor:
        frames = []
        for camera in self.cameras:
            if camera not in images:
                raise TrainError(f"the observation has no camera {camera!r}")
            image = images[camera]
            ok, encoded = cv2.imencode(
                ".jpg", image[:, :, ::-1], [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY]
            )
            if not ok:
                raise TrainError(f"cannot encode the {camera} image")
            # Decoded as training decodes the stored frames: the policy sees the same pixels.
            decoded = decode_jpeg(encoded.tobytes(), self.image_size)
            frames.append(decoded.transpose(2, 0, 1))
        array = np.stack(frames)[None].astype(np.float32) / 255.0
        return torch.from_numpy(array).to(self.device)

    def _task(self, task: str) -> torch.Tensor:
        index = self.tasks.get(task)
        if index is None and self.policy.spec.adapter == "task-moe":
            raise TrainError(f"task {task!r} was never trained (task experts: {self.tasks.keys})")
        return torch.tensor([index or 0], device=self.device)

    def _run(
        self,
        images: dict[str, np.ndarray],
        state: np.ndarray,
        task: str,
        instruction: str,
        noise: np.ndarray,
    ) -> tuple[np.ndarray, Features]:
        state_t = torch.from_numpy(self.normalizer.state(np.asarray(state, np.float32))[None])
        actions, features = self.policy.sample(
            self._images(images),
            state_t.to(self.device),
            [instruction],
            self._task(task),
            torch.from_numpy(noise[None].astype(np.float32)).to(self.device),
        )
        return self.normalizer.unnormalize_action(actions[0].cpu().numpy()), features

    def act(self, observation: Any, task: str, instruction: str) -> np.ndarray:
        """(H, action_dim) float32 actions for a `sim.Observation`."""
        noise = self._rng.standard_normal((self.chunk, self.policy.spec.action_dim))
        actions, _ = self._run(observation.images, observation.state, task, instruction, noise)
        return actions

    def features(
        self,
        images: dict[str, np.ndarray],
        state: np.ndarray,
        task: str,
        instruction: str,
        noise_seed: int = 0,
    ) -> dict[str, np.ndarray | None]:
        """z, the immediate and horizon action features, alpha per layer, the transition
        branch's normalised contribution per layer (Sec. 4.5), skill probabilities."""
        noise = np.random.default_rng(noise_seed).standard_normal(
            (self.chunk, self.policy.spec.action_dim)
        )
        actions, f = self._run(images, state, task, instruction, noise)
        hidden = f.hidden[0].cpu().numpy()
        return {
            "z": f.z[0].cpu().numpy(),
            "action_immediate": hidden[0],
            "action_horizon": hidden.mean(0),
            "alpha": None if f.alpha is None else f.alpha[0].cpu().numpy(),
            "transition_share": None
            if f.transition_share is None
            else f.transition_share[0].cpu().numpy(),
            "skill_probs": None if f.skill_probs is None else f.skill_probs[0].cpu().numpy(),
            "actions": actions,
        }

    def skill_name(self, index: int) -> str:
        """The name of expert `index`'s skill; its skill-base key where the base has no name."""
        key = self.skills.keys[index]
        return self.skill_names.get(key, key)


def load_policy(run_dir: Path, stage: int | None = None, device: str = "cpu") -> LoadedPolicy:
    """The policy after `stage` (None: the last completed stage) of a run."""
    run = RunDir(run_dir)
    done = run.completed_stages()
    if not done:
        raise TrainError(f"{run_dir}: no completed stage checkpoint")
    stage = done[-1] if stage is None else stage
    torch_device = torch.device(device)
    data = load_checkpoint(run.stage_checkpoint(stage), torch_device)
    state = restore_state(data, torch_device)
    if state.normalizer is None:
        raise TrainError(f"{run.stage_checkpoint(stage)}: checkpoint has no normaliser")
    return LoadedPolicy(
        state.policy,
        state.normalizer,
        state.tasks,
        dict(data.get("skill_names") or {}),
        state.skills,
        torch_device,
        stage,
    )
