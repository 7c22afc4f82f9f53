"""Annotated shards out to the formats trainers load: a LeRobot v3.0 dataset, skills included.

    from annotate.export import ExportConfig, export_lerobot
    report = export_lerobot(Path("shards"), Path("lerobot"), ExportConfig(prompt="skill"))
"""

from annotate.export.config import ExportConfig
from annotate.export.errors import ExportError
from annotate.export.lerobot import ExportReport, export_lerobot, format_report
from annotate.export.skills import EpisodeSkills, read_skills

__all__ = [
    "EpisodeSkills",
    "ExportConfig",
    "ExportError",
    "ExportReport",
    "export_lerobot",
    "format_report",
    "read_skills",
]
