"""Offline metrics on held-out demos: action-chunk error and skill prediction accuracy.

Cheap signals written after every stage for every task seen so far; closed-loop success (the
evaluator's R matrix) is what the paper reports, these say whether a model fits what it saw.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from train.dataset import build_samples, skill_key, step_rng
from train.episodes import Episode
from train.model import SCEPolicy
from train.normalize import Normalizer
from train.registry import Registry


@torch.no_grad()
def offline_metrics(
    policy: SCEPolicy,
    episodes: list[Episode],
    normalizer: Normalizer,
    skills: Registry,
    tasks: Registry,
    shared_skills: bool,
    frame_stride: int = 2,
    batch_size: int = 128,
    seed: int = 0,
) -> dict[str, Any]:
    """Per task: MSE of the sampled chunk vs the demo (env action units, real steps only), MSE
    of the first action, the skill head's accuracy, and the chunk MSE with the true skill in
    place of the head's prediction (the last two None without a skill head): their gap is what
    the head's mistakes cost, apart from what the experts forgot."""
    policy.eval()
    device = next(policy.parameters()).device
    # A skill that only held-out demos show gets an index the head cannot predict: it counts
    # as a miss instead of failing the run.
    labels = Registry(list(skills.keys))
    labels.add([skill_key(e, i, shared_skills) for e in episodes for i in range(e.frames)])
    out: dict[str, Any] = {}
    for task in sorted({e.task for e in episodes}):
        group = [e for e in episodes if e.task == task]
        samples = build_samples(
            group,
            policy.spec.cameras,
            policy.spec.chunk,
            normalizer,
            labels,
            tasks,
            shared_skills,
            policy.spec.image_size,
            cache_mb=1024,
        )
        rows = np.arange(0, len(samples), frame_stride)
        sq_err, first_err, counts, correct, labelled = 0.0, 0.0, 0.0, 0, 0
        true_sq_err: float | None = None
        for start in range(0, len(rows), batch_size):
            chunk_rows = rows[start : start + batch_size]
            images = torch.from_numpy(samples.images(chunk_rows)).float().div_(255.0).to(device)
            state = torch.from_numpy(samples.state[chunk_rows]).to(device)
            instructions = [samples.instructions[i] for i in samples.instruction[chunk_rows]]
            task_ids = torch.from_numpy(samples.task[chunk_rows]).to(device)
            noise = torch.from_numpy(
                step_rng(seed, 0, start, "offline")
                .standard_normal((len(chunk_rows), policy.spec.chunk, policy.spec.action_dim))
                .astype(np.float32)
            ).to(device)
            pred, features = policy.sample(images, state, instructions, task_ids, noise)
            pred_env = normalizer.unnormalize_action(pred.cpu().numpy())
            true_env = normalizer.unnormalize_action(samples.actions[chunk_rows])
            mask = samples.mask[chunk_rows]
            err = ((pred_env - true_env) ** 2).mean(-1)
            sq_err += float((err * mask).sum())
            counts += float(mask.sum())
            first_err += float(err[:, 0].sum())
            if features.skill_probs is not None:
                predicted = features.skill_probs.argmax(-1).cpu().numpy()
                truth = samples.skill[chunk_rows]
                correct += int((predicted == truth).sum())
                labelled += len(truth)
                # A label the head cannot output keeps the head's choice.
                known = (truth >= 0) & (truth < features.skill_probs.shape[-1])
                given = torch.from_numpy(np.where(known, truth, predicted)).long().to(device)
                told, _ = policy.sample(images, state, instructions, task_ids, noise, skill=given)
                told_err = ((normalizer.unnormalize_action(told.cpu().numpy()) - true_env) ** 2)
                true_sq_err = (true_sq_err or 0.0) + float((told_err.mean(-1) * mask).sum())
        out[task] = {
            "episodes": len(group),
            "samples": len(rows),
            "action_mse": sq_err / max(counts, 1.0),
            "first_action_mse": first_err / max(len(rows), 1),
            "skill_accuracy": correct / labelled if labelled else None,
            "action_mse_true_skill": None
            if true_sq_err is None
            else true_sq_err / max(counts, 1.0),
        }
    policy.train()
    return out
