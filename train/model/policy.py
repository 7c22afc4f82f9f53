"""The policy of paper Eq. (1): z = Phi(o, l), e = Psi(r), c = [z; e], A = Theta(c).

Read top to bottom: the condition (vision, language, state), the skill distribution p (Eq. 2),
the decoder with an adapter in parallel to every block, the flow-matching loss (Sec. 3.5) and the
Euler sampler used at inference.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import cast

import torch
from torch import nn
from torch.nn import functional as F

from train.model.decoder import ActionDecoder
from train.model.dete import DETE, SkillHead, TaskExperts
from train.model.language import FrozenSentenceLanguage, LearnedLanguage
from train.model.spec import PolicySpec
from train.model.vision import VisionEncoder


@dataclass
class Batch:
    """A training batch; images in [0, 1], state and actions normalised."""

    images: torch.Tensor  # (B, cameras, 3, S, S)
    state: torch.Tensor  # (B, D)
    instructions: list[str]
    actions: torch.Tensor  # (B, H, A)
    mask: torch.Tensor  # (B, H), 1 where the chunk holds a real action
    skill: torch.Tensor  # (B,) expert index of the sample's skill
    task: torch.Tensor  # (B,) task index

    def to(self, device: torch.device) -> Batch:
        """The batch on `device`: tensors copied without blocking, instructions as they are."""
        return Batch(
            images=self.images.to(device, non_blocking=True),
            state=self.state.to(device, non_blocking=True),
            instructions=self.instructions,
            actions=self.actions.to(device, non_blocking=True),
            mask=self.mask.to(device, non_blocking=True),
            skill=self.skill.to(device, non_blocking=True),
            task=self.task.to(device, non_blocking=True),
        )


@dataclass
class Features:
    """Intermediate features for the drift and alpha analyses (Sec. 4.4-4.5)."""

    z: torch.Tensor  # (B, hidden) fused vision-language feature
    hidden: torch.Tensor  # (B, H, hidden) last decoder hidden state at the action positions
    alpha: torch.Tensor | None  # (B, layers) DETE fusion coefficients
    skill_probs: torch.Tensor | None  # (B, K)
    # (B, layers) the transition branch's normalised contribution (Sec. 4.5):
    # (1 - alpha) |dy_tr| / (alpha |dy_exe| + (1 - alpha) |dy_tr|)
    transition_share: torch.Tensor | None = None


class SCEPolicy(nn.Module):
    """The policy of every method: camera CNNs, language encoder and state projection give the
    condition c; a flow-matching decoder predicts the action chunk, with DETE or task experts
    as adapters when `spec` asks for them (`grow` adds experts and keeps every old weight)."""

    def __init__(self, spec: PolicySpec) -> None:
        super().__init__()
        self.spec = spec
        m = spec.model
        self.vision = VisionEncoder(len(spec.cameras), m.vision_channels, m.hidden)
        self.language: nn.Module
        if m.language == "frozen":
            assert m.language_path is not None
            self.language = FrozenSentenceLanguage(m.language_path, m.hidden)
        else:
            self.language = LearnedLanguage(m.hidden)
        self.fuse = nn.Sequential(
            nn.Linear(2 * m.hidden, m.hidden), nn.GELU(), nn.Linear(m.hidden, m.hidden)
        )
        self.psi = nn.Sequential(
            nn.Linear(spec.state_dim, m.hidden), nn.GELU(), nn.Linear(m.hidden, m.hidden)
        )
        self.decoder = ActionDecoder(m.hidden, m.heads, m.layers, spec.action_dim, spec.chunk)
        cond = 2 * m.hidden
        self.skill_head: SkillHead | None = None
        self.adapters = nn.ModuleList()
        if spec.adapter == "dete":
            self.skill_head = SkillHead(cond, m.hidden)
            self.adapters.extend(
                DETE(
                    m.hidden,
                    cond,
                    m.adapter_dim,
                    m.transition_experts,
                    execution=spec.execution,
                    transition=spec.transition,
                )
                for _ in range(m.layers)
            )
        elif spec.adapter == "task-moe":
            self.adapters.extend(TaskExperts(m.hidden, m.adapter_dim) for _ in range(m.layers))
        # Rebuild the growth history chunk by chunk, so a checkpoint's tensors fit one to one.
        chunks_skills, chunks_tasks = spec.skill_chunks, spec.task_chunks
        self.spec = dataclasses.replace(spec, skill_chunks=(), task_chunks=())
        for count in chunks_skills:
            self.grow(skills=count)
        for count in chunks_tasks:
            self.grow(tasks=count)

    # -- growth ---------------------------------------------------------------------------
    def grow(self, skills: int = 0, tasks: int = 0) -> list[nn.Parameter]:
        """Add experts for new skills (DETE) or new tasks (Task-MoE), keeping every old weight."""
        new: list[nn.Parameter] = []
        if self.spec.adapter == "dete" and skills > 0:
            assert self.skill_head is not None
            new += self.skill_head.grow(skills)
            for adapter in self.adapters:
                new += cast(DETE, adapter).grow(skills)  # a ModuleList yields plain Modules
            self.spec = dataclasses.replace(
                self.spec, skill_chunks=(*self.spec.skill_chunks, skills)
            )
        if self.spec.adapter == "task-moe" and tasks > 0:
            for adapter in self.adapters:
                new += cast(TaskExperts, adapter).grow(tasks)
            self.spec = dataclasses.replace(self.spec, task_chunks=(*self.spec.task_chunks, tasks))
        return new

    def adapter_parameters(self) -> list[nn.Parameter]:
        """What trains after the first stage when optim.trainable = adapters."""
        params = [p for a in self.adapters for p in a.parameters()]
        if self.skill_head is not None:
            params += list(self.skill_head.parameters())
        return params

    # -- forward --------------------------------------------------------------------------
    def condition(
        self, images: torch.Tensor, state: torch.Tensor, instructions: list[str]
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """(z, e), each (B, hidden): the fused vision and language feature, and
        the state feature."""
        z = self.fuse(torch.cat([self.vision(images), self.language(instructions)], dim=-1))
        return z, self.psi(state)

    def skill_logits(self, z: torch.Tensor, e: torch.Tensor) -> torch.Tensor | None:
        """The skill head's logits (B, skills) from z and e; None without a
        head or before it has a skill."""
        if self.skill_head is None or self.skill_head.skills == 0:
            return None
        return self.skill_head(torch.cat([z, e], dim=-1))

    def velocity(
        self,
        z: torch.Tensor,
        e: torch.Tensor,
        x_t: torch.Tensor,
        t: torch.Tensor,
        probs: torch.Tensor | None,
        route: torch.Tensor | None,
        measure: bool = False,
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor | None, torch.Tensor | None]:
        """Velocity (B, H, A), last hidden state at the action positions, alphas (B, L) and,
        with `measure`, the transition branch's share (B, L) (Sec. 4.5)."""
        c = torch.cat([z, e], dim=-1)
        if probs is not None and self.spec.model.detach_skill_probs:
            probs = probs.detach()  # only lambda L_skill trains the head (model.detach_skill_probs)
        y = self.decoder.tokens(z, e, x_t, t)
        alphas: list[torch.Tensor] = []
        shares: list[torch.Tensor] = []
        for index, block in enumerate(self.decoder.blocks):
            out = block(y)
            if self.spec.adapter == "dete":
                assert probs is not None
                delta, alpha, share = self.adapters[index](y, c, probs, route, measure)
                alphas.append(alpha)
                if share is not None:
                    shares.append(share)
                out = out + delta
            elif self.spec.adapter == "task-moe":
                assert route is not None
                out = out + self.adapters[index](y, route)
            y = out
        hidden = self.decoder.norm(y[:, 2:])
        return (
            self.decoder.out(hidden),
            hidden,
            torch.stack(alphas, -1) if alphas else None,
            torch.stack(shares, -1) if shares else None,
        )

    def loss(
        self,
        batch: Batch,
        noise: torch.Tensor,
        t: torch.Tensor,
        skill_weight: float,
        label_route: torch.Tensor | None = None,
    ) -> dict[str, torch.Tensor]:
        """L = L_flow + lambda L_skill (Sec. 3.5); noise and t come from the caller's RNG.

        label_route: (B,) bool, True where the sample's execution expert is its annotated skill
        and False where it is the skill head's argmax (model.train_routing); None: all labels.
        """
        z, e = self.condition(batch.images, batch.state, batch.instructions)
        logits = self.skill_logits(z, e)
        probs = torch.softmax(logits, dim=-1) if logits is not None else None
        # By default execution experts are trained on the annotated skill (teacher forcing); at
        # inference the argmax of p routes (Eq. 3), so the skill head's accuracy matters there.
        route = batch.task if self.spec.adapter == "task-moe" else batch.skill
        if label_route is not None and probs is not None:
            route = torch.where(label_route, batch.skill, probs.argmax(-1))
        tt = t[:, None, None]
        x_t = (1 - tt) * noise + tt * batch.actions  # linear path from noise (t=0) to data (t=1)
        target = batch.actions - noise
        pred, _, _, _ = self.velocity(z, e, x_t, t, probs, route)
        per_step = ((pred - target) ** 2).mean(-1)
        # Each sample weighs the same (its masked mean), so the mean over a batch split across
        # DDP ranks equals the mean over the whole batch.
        per_sample = (per_step * batch.mask).sum(-1) / batch.mask.sum(-1).clamp(min=1)
        flow = per_sample.mean()
        terms = {"flow": flow}
        total = flow
        if logits is not None:
            skill = F.cross_entropy(logits, batch.skill)  # Eq. (2)
            terms["skill"] = skill
            total = total + skill_weight * skill
        terms["loss"] = total
        return terms

    forward = loss  # what DistributedDataParallel calls

    @torch.no_grad()
    def sample(
        self,
        images: torch.Tensor,
        state: torch.Tensor,
        instructions: list[str],
        task: torch.Tensor,
        noise: torch.Tensor,
        steps: int | None = None,
        skill: torch.Tensor | None = None,
    ) -> tuple[torch.Tensor, Features]:
        """Euler integration of the learned velocity from noise to an action chunk.

        skill: (B,) the true skill of each sample instead of the skill head's prediction (p
        one-hot, the route that skill), for offline diagnostics; the head's p is still returned.
        """
        steps = steps or self.spec.model.flow_steps
        z, e = self.condition(images, state, instructions)
        logits = self.skill_logits(z, e)
        probs = torch.softmax(logits, dim=-1) if logits is not None else None
        route: torch.Tensor | None
        if self.spec.adapter == "task-moe":
            route = task
        elif probs is None:
            route = torch.zeros_like(task)
        elif self.spec.model.execution_routing == "soft":
            route = None  # the p-weighted mixture of the execution experts
        else:
            route = probs.argmax(-1)  # Eq. (3): hard routing by the predicted skill
        predicted = probs
        if skill is not None and probs is not None:
            probs = F.one_hot(skill, probs.shape[-1]).to(probs.dtype)
            route = skill  # probs exist only with a skill head, so never for task-moe
        x = noise
        hidden = torch.empty(0)
        alphas = shares = None
        for i in range(steps):
            t = torch.full((x.shape[0],), i / steps, device=x.device)
            # alpha and the branch shares are reported at the last Euler step, nearest the data
            last = i == steps - 1
            v, hidden, alphas, shares = self.velocity(z, e, x, t, probs, route, measure=last)
            x = x + v / steps
        return x, Features(
            z=z, hidden=hidden, alpha=alphas, skill_probs=predicted, transition_share=shares
        )
