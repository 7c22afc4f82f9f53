"""MuJoCo/robosuite task suite, scripted experts and the demo recorder.

The embedded source of demonstrations: real simulated demos to annotate and real environments to
evaluate in, without downloading a dataset. Nothing here imports the rest of the toolkit.
"""

from sim.env import SimEnv, make_env
from sim.errors import SimError
from sim.observation import CAMERAS, OBJECT_STATE_NAMES, STATE_MODES, STATE_NAMES, Observation
from sim.render import RenderSettings
from sim.tasks import TASKS, TaskSpec, get_task

__all__ = [
    "CAMERAS",
    "OBJECT_STATE_NAMES",
    "STATE_MODES",
    "STATE_NAMES",
    "TASKS",
    "Observation",
    "RenderSettings",
    "SimEnv",
    "SimError",
    "TaskSpec",
    "get_task",
    "make_env",
]
