"""`ExpertChain`: run scripted experts one after another, for tasks with several steps.

"Open the top drawer and put the bowl inside" is a drawer expert, then a pick-and-place. Each
stage but the last says when it is done through a `finished` property; the next stage then
starts its phase machine afresh from the current observation. Every stage is reset at the
start of the episode, so all of them hold the episode's start orientation (hand pointing down)
as their default, and share the episode's noise generator.
"""

from __future__ import annotations

import numpy as np

from sim.env import SimEnv
from sim.experts.base import PhaseMachine, ScriptedExpert
from sim.observation import Observation


class ExpertChain:
    """An `Expert` made of stages; the phase it reports is the running stage's own."""

    def __init__(self, *stages: ScriptedExpert) -> None:
        assert stages, "a chain needs at least one stage"
        self.stages = stages

    @property
    def stage(self) -> int:
        """Index of the running stage."""
        return self.index

    def reset(self, env: SimEnv, obs: Observation, rng: np.random.Generator) -> None:
        self.index = 0
        for stage in self.stages:
            stage.reset(env, obs, rng)

    def act(self, env: SimEnv, obs: Observation) -> tuple[np.ndarray, str]:
        current = self.stages[self.index]
        if self.index + 1 < len(self.stages) and getattr(current, "finished", False):
            self.index += 1
            current = self.stages[self.index]
            current.machine = PhaseMachine()
            current.plan(env, obs)
        return current.act(env, obs)
