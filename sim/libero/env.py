"""`make_libero_env`: a LIBERO task behind the same `SimEnv` interface as the robosuite suite.

The environment is LIBERO's own `OffScreenRenderEnv` (its scene, bddl goal predicates and
`check_success`); observations go through `sim.observation.from_robosuite`, so the images are
flipped to top-row-first and the state layout is `STATE_NAMES`, exactly as for the robosuite
tasks. An episode follows LIBERO's protocol: `seed`, `reset`, `set_init_state(init_states[i])`
with one of the task's 50 fixed initial states, then `wait_steps` zero-action steps.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from sim.env import CONTROL_FREQ, SimEnv, checked_settings
from sim.errors import SimError
from sim.libero.bddl import read_bddl
from sim.libero.config import import_libero
from sim.libero.release import SETTLE_STEPS, placed_objects, release_state
from sim.libero.suites import LiberoTaskSpec, get_libero_task
from sim.observation import CAMERAS, Observation
from sim.render import RenderMode, RenderSettings, apply_render_settings


def bddl_path(task: LiberoTaskSpec) -> Path:
    """The task's bddl file inside the installed libero."""
    libero = import_libero()
    return Path(libero.get_libero_path("bddl_files")) / task.libero_suite / f"{task.name}.bddl"


def load_init_states(task: LiberoTaskSpec) -> np.ndarray:
    """float64 (50, S): the task's fixed initial MuJoCo states (libero's `.pruned_init` file)."""
    import torch

    libero = import_libero()
    folder = Path(libero.get_libero_path("init_states")) / task.libero_suite
    path = folder / f"{task.name}.pruned_init"
    if not path.exists():
        raise SimError(f"{path}: no initial states for {task.id}")
    # A pickled numpy array written by torch.save; libero itself loads it the same way.
    states = torch.load(path, weights_only=False)
    return np.asarray(states, dtype=np.float64)


class LiberoEnv(SimEnv):
    """One LIBERO task: `reset(i)` starts from fixed initial state i (of `len(init_states)`).

    Actions are OSC_POSE deltas, as for every `SimEnv`. `raw` is the robosuite environment
    inside LIBERO's wrapper (`wrapper`), so experts read object and fixture poses from it.
    release_check: success (libero's `check_success`) counts only once every object the goal
    places is released (`sim.libero.release`); False gives libero's bare check.
    """

    task: LiberoTaskSpec

    def __init__(
        self,
        task: LiberoTaskSpec,
        cameras: tuple[str, ...],
        image_size: int,
        seed: int,
        render: RenderSettings,
        release_check: bool = True,
    ) -> None:
        self.task = task
        self.release_check = release_check
        # The objects whose placement must be let go of before success counts.
        self.placed = placed_objects(read_bddl(bddl_path(task)).goal)
        self.cameras = cameras
        self.image_size = image_size
        self.seed = seed
        # LIBERO's scenes have no fixed object slots, so its policies see the robot state only.
        self.state_mode = "robot"
        import_libero()
        from libero.libero.envs import OffScreenRenderEnv

        self.wrapper: Any = OffScreenRenderEnv(
            bddl_file_name=str(bddl_path(task)),
            use_camera_obs=bool(cameras),
            camera_names=[CAMERAS[c] for c in cameras] or ["agentview"],
            camera_heights=image_size,
            camera_widths=image_size,
            control_freq=CONTROL_FREQ,
            # Our wrapper enforces the task horizon; LIBERO's own would end episodes early.
            horizon=10 * task.horizon,
            ignore_done=True,
            # Every episode starts from a full fixed MuJoCo state, so the compiled model can be
            # kept: a hard reset rebuilds the scene (~4 s).
            hard_reset=False,
        )
        self.raw = self.wrapper.env
        if cameras:
            apply_render_settings(self.raw, render, image_size)
        self._gate_cameras()
        self.init_states = load_init_states(task)
        self.init_index = 0
        self.steps = 0
        self._settled_for = 0  # steps in a row with libero's check and the release holding
        self._checked_at = -1  # the step `_settled_for` was last counted at
        self._last_raw: dict[str, np.ndarray] = {}

    def reset(self, seed: int | None = None) -> Observation:
        """Start from fixed initial state `seed % len(init_states)` (LIBERO's protocol).

        seed: the initial-state index (None: the environment's seed). The environment is seeded
        with it too, then reset, set to the state, and stepped `wait_steps` times with zero
        actions; the returned observation is the first the policy sees (step 0).
        """
        index = (self.seed if seed is None else seed) % len(self.init_states)
        self.init_index = index
        for robot in self.raw.robots:
            robot.gripper.current_action = np.zeros(robot.gripper.dof)
        self._cameras_drawn = True
        self.wrapper.seed(index)
        self.wrapper.reset()
        raw = self.wrapper.set_init_state(self.init_states[index])
        for _ in range(self.task.wait_steps):
            raw, *_ = self.raw.step(np.zeros(7))
        self.steps = 0
        self._settled_for, self._checked_at = 0, -1
        return self._observe(raw)

    def success(self) -> bool:
        """LIBERO's goal predicate (`check_success`: every bddl goal atom holds); with the
        release check, only once it has held for `SETTLE_STEPS` steps in a row with every object
        the goal places released (fingers open, untouched, at rest)."""
        if not self.release_check or not self.placed:
            return bool(self.wrapper.check_success())
        # Counted once per step, however often it is asked (the evaluator asks again at the end).
        if self._checked_at != self.steps:
            self._checked_at = self.steps
            holds = bool(self.wrapper.check_success())
            holds = holds and release_state(self.raw, self.placed).released
            self._settled_for = self._settled_for + 1 if holds else 0
        return self._settled_for >= SETTLE_STEPS

    def set_sim_state(self, state: np.ndarray) -> Observation:
        """Restore a flattened MuJoCo state and return the observation there."""
        self._cameras_drawn = True
        raw = self.wrapper.regenerate_obs_from_state(np.asarray(state, dtype=np.float64))
        return self._observe(raw)

    def site_pos(self, name: str) -> np.ndarray:
        """Privileged world position (m) of a MuJoCo site (fixture regions, handles)."""
        return np.asarray(self.raw.sim.data.get_site_xpos(name), dtype=np.float64).copy()

    def body_pos(self, name: str) -> np.ndarray:
        """Privileged world position (m) of a MuJoCo body (fixtures have no observation keys)."""
        return np.asarray(self.raw.sim.data.get_body_xpos(name), dtype=np.float64).copy()

    def geom_pos(self, name: str) -> np.ndarray:
        """Privileged world position (m) of a MuJoCo geom (drawer handles have no site)."""
        return np.asarray(self.raw.sim.data.get_geom_xpos(name), dtype=np.float64).copy()

    def joint_qpos(self, name: str) -> float:
        """Position of a one-degree-of-freedom joint (drawer slide m, knob rad)."""
        return float(self.raw.sim.data.get_joint_qpos(name))

    def close(self) -> None:
        self.wrapper.close()


def make_libero_env(
    task: str | LiberoTaskSpec,
    cameras: Sequence[str] = ("agentview", "eye_in_hand"),
    image_size: int = 128,
    seed: int = 0,
    render: RenderMode | RenderSettings = "cheap",
    release_check: bool = True,
) -> LiberoEnv:
    """Build the LIBERO environment for `task` (an id, `<suite>:<index>`, or a spec).

    cameras: canonical names from `sim.CAMERAS` (empty for state-only, ~80 steps/s).
    image_size: square side in pixels; 128 is LIBERO's own and, on llvmpipe, no slower than 84.
    render: "cheap" (no shadows, reflections or anti-aliasing; the default) or "default".
    release_check: success only after the release of placed objects (the default); False
    gives libero's bare `check_success`, which also holds while the hand still holds them.
    """
    spec = get_libero_task(task) if isinstance(task, str) else task
    settings = checked_settings(cameras, image_size, render)
    return LiberoEnv(spec, tuple(cameras), image_size, seed, settings, release_check)
