"""PLACEHOLDER: being written."""

from __future__ import annotations

from sim.experts.base import ScriptedExpert


class NutAssemblyExpert(ScriptedExpert):
    def __init__(self, *args: object) -> None:
        raise NotImplementedError
