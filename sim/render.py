"""Render settings for offscreen cameras on the CPU.

Rendering dominates the cost of recording and of closed-loop evaluation on llvmpipe: shadows,
reflections and multisampling roughly triple the per-frame time, and none of them helps a policy
that sees 64-128 px images. The cheap settings are the default.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

import mujoco

RenderMode = Literal["cheap", "default"]


@dataclass(frozen=True)
class RenderSettings:
    """What the offscreen renderer draws. `cheap()` is the default; `default()` is robosuite's."""

    shadows: bool
    reflections: bool
    multisamples: int
    # Shrink the offscreen framebuffer to the image size instead of robosuite's 640x480.
    fit_buffer: bool

    @classmethod
    def cheap(cls) -> RenderSettings:
        return cls(shadows=False, reflections=False, multisamples=0, fit_buffer=True)

    @classmethod
    def default(cls) -> RenderSettings:
        return cls(shadows=True, reflections=True, multisamples=4, fit_buffer=False)

    @classmethod
    def named(cls, mode: RenderMode) -> RenderSettings:
        return cls.cheap() if mode == "cheap" else cls.default()


def apply_render_settings(env: Any, settings: RenderSettings, image_size: int) -> None:
    """Apply `settings` to a constructed robosuite env that has an offscreen render context.

    MuJoCo reads the multisample count and buffer size when the GL context is created, so the
    context is rebuilt after the model is changed.
    """
    model = env.sim.model._model
    if not settings.shadows:
        model.light_castshadow[:] = 0
    if not settings.reflections:
        model.mat_reflectance[:] = 0.0
    model.vis.quality.offsamples = settings.multisamples
    if settings.fit_buffer:
        model.vis.global_.offwidth = image_size
        model.vis.global_.offheight = image_size
    context = env.sim._render_context_offscreen
    if context is None:
        return
    context.con.free()
    context._set_mujoco_context_and_buffers()
    context.scn.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = int(settings.shadows)
    context.scn.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = int(settings.reflections)


def make_context_current(env: Any) -> None:
    """Make `env`'s offscreen GL context the current one, before it draws.

    robosuite's renderer makes its context current only when it is created, then draws into
    whichever context is current: with two environments alive in one process the older one
    drew with the newer one's buffers (garbage images), and closing any environment left none
    current. Measured here: a Lift image differed by 218/255 on average after a second
    environment was made.
    """
    context = env.sim._render_context_offscreen
    if context is not None:
        context.gl_ctx.make_current()
