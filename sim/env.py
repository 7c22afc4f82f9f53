"""`make_env`: a robosuite task whose observations follow the recorder's conventions."""

from __future__ import annotations

import os
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from typing import Any

import numpy as np

from sim.errors import SimError
from sim.model_xml import portable_xml
from sim.observation import CAMERAS, STATE_MODES, Observation, from_robosuite, object_state
from sim.render import RenderMode, RenderSettings, apply_render_settings, make_context_current
from sim.tasks import TaskSpec, get_task

CONTROL_FREQ = 20  # Hz; one action per control step


def _import_robosuite() -> Any:
    # EGL renders offscreen on the CPU through Mesa; it must be chosen before mujoco loads GL.
    os.environ.setdefault("MUJOCO_GL", "egl")
    os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])
    import robosuite

    return robosuite


@contextmanager
def _seeded_global_numpy(seed: int) -> Iterator[None]:
    """robosuite samples initial states from numpy's global generator; seed it, then restore it."""
    saved = np.random.get_state()
    np.random.seed(seed)
    try:
        yield
    finally:
        np.random.set_state(saved)


class SimEnv:
    """One task's environment: `reset(seed)` and `step(action)` return `Observation`s.

    Actions are robosuite OSC_POSE deltas, float (7,): position delta in [-1, 1] (x 0.05 m),
    axis-angle rotation delta in [-1, 1] (x 0.5 rad), gripper command (-1 open, +1 close).
    """

    def __init__(
        self,
        task: TaskSpec,
        cameras: tuple[str, ...],
        image_size: int,
        seed: int,
        render: RenderSettings,
        state: str = "robot",
    ) -> None:
        self.task = task
        self.cameras = cameras
        self.image_size = image_size
        self.seed = seed
        self.state_mode = state
        robosuite = _import_robosuite()
        controller = robosuite.load_controller_config(default_controller="OSC_POSE")
        with _seeded_global_numpy(seed):
            self.raw = robosuite.make(
                task.env_name,
                robots="Panda",
                controller_configs=controller,
                has_renderer=False,
                has_offscreen_renderer=bool(cameras),
                use_camera_obs=bool(cameras),
                camera_names=[CAMERAS[c] for c in cameras] or "agentview",
                camera_heights=image_size,
                camera_widths=image_size,
                control_freq=CONTROL_FREQ,
                # Our wrapper enforces the task horizon; robosuite's own would end episodes early.
                horizon=10 * task.horizon,
                ignore_done=True,
                # A soft reset keeps the compiled model: ~60 ms instead of ~1 s per episode.
                hard_reset=False,
                reward_shaping=False,
                **task.env_kwargs,
            )
        if cameras:
            apply_render_settings(self.raw, render, image_size)
        self._gate_cameras()
        self.steps = 0
        self._last_raw: dict[str, np.ndarray] = {}

    def reset(self, seed: int | None = None) -> Observation:
        """Reset to the seeded random initial state (object placement, joint noise)."""
        seed = self.seed if seed is None else seed
        # robosuite's soft reset forgets the gripper's smoothed command, so an episode would
        # depend on how the previous one ended; clear it to make a seed fully reproducible.
        for robot in self.raw.robots:
            robot.gripper.current_action = np.zeros(robot.gripper.dof)
        self._cameras_drawn = True
        with _seeded_global_numpy(seed):
            raw = self.raw.reset()
        self.steps = 0
        return self._observe(raw)

    def step(
        self, action: np.ndarray, render: bool = True
    ) -> tuple[Observation, float, bool, dict[str, Any]]:
        """Apply one action; `done` is True at the task horizon or on success.

        render=False skips drawing the cameras for this step: the observation then has no
        images (`images == {}`), everything else is the same. A step drawn after skipped ones
        gives the very images it would have given had every step been drawn.
        """
        action = np.asarray(action, dtype=np.float64)
        if action.shape != (7,) or not np.all(np.isfinite(action)):
            raise SimError(f"action must be 7 finite numbers, got shape {action.shape}")
        self._cameras_drawn = render
        raw, reward, _, info = self.raw.step(np.clip(action, -1.0, 1.0))
        self.steps += 1
        success = self.success()
        info = {**info, "success": success}
        done = success or self.steps >= self.task.horizon
        return self._observe(raw), float(reward), done, info

    def _gate_cameras(self) -> None:
        # Rendering is most of a step's cost on the CPU, and a chunk policy looks at one
        # observation in H. Each camera observable keeps its sampling clock (robosuite samples
        # a camera at a fixed substep of every step); only the drawing is skipped while
        # `_cameras_drawn` is False, so a drawn step gives the image drawing every step gives.
        from robosuite.utils.observables import sensor

        self._cameras_drawn = True
        for camera in self.cameras:
            name = f"{CAMERAS[camera]}_image"
            draw = self.raw._observables[name]._sensor
            blank = np.zeros((self.image_size, self.image_size, 3), np.uint8)

            @sensor(modality=draw.__modality__)
            def gated(
                obs_cache: dict[str, Any], draw: Any = draw, blank: np.ndarray = blank
            ) -> np.ndarray:
                if not self._cameras_drawn:
                    return blank
                make_context_current(self.raw)
                return draw(obs_cache)

            self.raw.modify_observable(name, "sensor", gated)

    def success(self) -> bool:
        """The task's own success check."""
        return bool(self.raw._check_success())

    def object_quat(self, name: str) -> np.ndarray:
        """Privileged world orientation (xyzw) of a task object, from the latest observation."""
        key = f"{name}_quat"
        if key in self._last_raw:
            return np.asarray(self._last_raw[key], dtype=np.float64)
        raise SimError(f"task {self.task.id} has no object orientation {key!r}")

    def object_pos(self, name: str) -> np.ndarray:
        """Privileged world position (m) of a task object, from the latest observation."""
        key = f"{name}_pos"
        if key in self._last_raw:
            return np.asarray(self._last_raw[key], dtype=np.float64)
        raise SimError(f"task {self.task.id} has no object position {key!r}")

    def sim_state(self) -> np.ndarray:
        """Flattened MuJoCo state (time, qpos, qvel), as robosuite's `states` arrays store it."""
        return np.asarray(self.raw.sim.get_state().flatten(), dtype=np.float64)

    def set_sim_state(self, state: np.ndarray) -> Observation:
        """Restore a state from `sim_state()` and return the observation there."""
        self._cameras_drawn = True
        self.raw.sim.set_state_from_flattened(np.asarray(state, dtype=np.float64))
        self.raw.sim.forward()
        return self._observe(self.raw._get_observations(force_update=True))

    def model_xml(self) -> str:
        """The compiled model's MJCF, for recorders that store it beside the states; asset
        paths are relative to their package (`sim.model_xml.portable_xml`), so the bytes do
        not depend on the install path."""
        return portable_xml(str(self.raw.model.get_xml()))

    def close(self) -> None:
        self.raw.close()

    def _observe(self, raw: dict[str, np.ndarray]) -> Observation:
        self._last_raw = raw
        drawn = self.cameras if self._cameras_drawn else ()
        objects = object_state(raw, self.task.objects) if self.state_mode != "robot" else None
        return from_robosuite(raw, drawn, time=self.steps / CONTROL_FREQ, objects=objects)

    def __enter__(self) -> SimEnv:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def make_env(
    task: str | TaskSpec,
    cameras: Sequence[str] = ("agentview", "eye_in_hand"),
    image_size: int = 84,
    seed: int = 0,
    render: RenderMode | RenderSettings = "cheap",
    state: str = "robot",
) -> SimEnv:
    """Build the environment for `task`.

    cameras: canonical names from `sim.CAMERAS` (empty for state-only, the fastest).
    image_size: square image side in pixels (64-128 keeps CPU rendering affordable).
    render: "cheap" (no shadows, reflections or anti-aliasing; the default) or "default".
    state: "robot" (`Observation.state` is the robot's, `STATE_NAMES`) or "robot+objects"
    (followed by the object state, `OBJECT_STATE_NAMES`).
    """
    spec = get_task(task) if isinstance(task, str) else task
    settings = checked_settings(cameras, image_size, render)
    checked_state_mode(state)
    return SimEnv(spec, tuple(cameras), image_size, seed, settings, state)


def checked_state_mode(state: str) -> str:
    """`state` if it is one of `STATE_MODES`, else a one-line error."""
    if state not in STATE_MODES:
        raise SimError(f"unknown state mode {state!r}; known: {', '.join(STATE_MODES)}")
    return state


def checked_settings(
    cameras: Sequence[str], image_size: int, render: RenderMode | RenderSettings
) -> RenderSettings:
    """The render settings of an environment, after a one-line error for bad camera or size."""
    unknown = [c for c in cameras if c not in CAMERAS]
    if unknown:
        raise SimError(f"unknown camera(s) {unknown}; known: {', '.join(CAMERAS)}")
    if not 16 <= image_size <= 512:
        raise SimError(f"image_size must be within 16..512 px, got {image_size}")
    return render if isinstance(render, RenderSettings) else RenderSettings.named(render)
