"""One `sce-annotate` run: inputs -> Phase 1 (workers) -> Phase 2 in stream order -> shards.

Reading, segmentation and encoding run in parallel (`annotate.executor`); grounding and the
skill base update run in the main process in demonstration-stream order, so the skill base and
the shards do not depend on the number of workers. Every `flush_every` episodes the open parts
are written, the skill base is committed and the manifest is saved, in that order: a kill at any
point loses at most the episodes since the last flush, and `--resume` redoes exactly those.
"""

from __future__ import annotations

import hashlib
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from tqdm import tqdm

from annotate.config import AnnotateConfig
from annotate.errors import AnnotateError
from annotate.executor import ordered_map
from annotate.grounding import KnownSkill, get_grounder, ground_all
from annotate.manifest import Manifest, load_manifest, save_manifest
from annotate.prepare import PreparedEpisode, prepare_input
from annotate.preview import write_preview
from annotate.readers.detect import iter_inputs
from annotate.shards import DATA_DIR, EpisodeRows, Layout, part_path, schema, write_part
from skillbase import dumps, open_session, save

SKILLBASE_COPY = "skillbase.json"


@dataclass
class RunSummary:
    """What a run did, for the closing table."""

    run: str
    episodes: int = 0
    frames: int = 0
    segments: int = 0
    skills_added: int = 0
    skills_reused: int = 0
    skipped: list[dict[str, str]] = field(default_factory=list)
    duplicates: int = 0
    sequences: dict[str, list[str]] = field(default_factory=dict)  # task -> first episode's skills
    seconds: float = 0.0


def _now() -> str:
    return datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%SZ")


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _remove_leftovers(out: Path, manifest: Manifest) -> None:
    """Parts the manifest does not list (an interrupted flush) and temporary files."""
    data = out / DATA_DIR
    if not data.exists():
        return
    for path in sorted(data.rglob("*")):
        relative = str(path.relative_to(out))
        if path.is_file() and (path.name.startswith(".") or relative not in manifest.parts):
            path.unlink()


class _Run:
    """The state of one run between flushes."""

    def __init__(self, out: Path, manifest: Manifest, config: AnnotateConfig, run_id: str,
                 session: Any, summary: RunSummary) -> None:
        self.out, self.manifest, self.config = out, manifest, config
        self.run_id, self.session, self.summary = run_id, session, summary
        self.grounder = get_grounder(config.grounding.grounder, config.grounding)
        self.pending: dict[str, list[EpisodeRows]] = {}
        self.entries: list[dict[str, Any]] = []

    def layout_for(self, episode: PreparedEpisode) -> Layout:
        layout = Layout(episode.state_names, int(episode.action.shape[1]), tuple(episode.images))
        if self.manifest.layout is None:
            self.manifest.layout = layout
        elif layout != self.manifest.layout:
            raise AnnotateError(
                f"{episode.source.path} episode {episode.source.key}: its layout "
                f"({layout.to_json()}) differs from the shards' ({self.manifest.layout.to_json()})"
            )
        return layout

    def add(self, episode: PreparedEpisode) -> list[tuple[int, str]]:
        """Ground the episode's segments (stream order), assign skills, buffer its rows.

        Returns the (skill id, skill name) of each segment.
        """
        self.layout_for(episode)
        known = [KnownSkill(s.id, s.name, s.description) for s in self.session.skills]
        candidates = ground_all(self.grounder, episode.views, known)
        assigned: list[tuple[int, str]] = []
        for candidate in candidates:
            name, description = candidate.name, candidate.description
            if candidate.existing_id is not None and 0 <= candidate.existing_id < len(known):
                name = known[candidate.existing_id].name  # counted against the named skill
            assignment = self.session.match_or_add(
                name, description, task=episode.task, episode=episode.episode_id
            )
            if assignment.added:
                self.summary.skills_added += 1
            else:
                self.summary.skills_reused += 1
            assigned.append((assignment.skill.id, assignment.skill.name))
        task_index = self.manifest.task_index(episode.task)
        index = len(self.manifest.episodes) + len(self.entries)
        rows = EpisodeRows(
            episode_id=episode.episode_id,
            episode_index=index,
            task=episode.task,
            task_index=task_index,
            instruction=episode.instruction,
            timestamps=episode.timestamps,
            state=episode.state,
            action=episode.action,
            images=episode.images,
            segments=episode.segments,
            skills=assigned,
        )
        self.pending.setdefault(episode.task, []).append(rows)
        self.entries.append(
            {
                "episode_id": episode.episode_id,
                "episode_index": index,
                "task": episode.task,
                "task_index": task_index,
                "instruction": episode.instruction,
                "frames": episode.length,
                "segments": len(episode.segments),
                "skills": [skill_id for skill_id, _ in assigned],
                "source": {
                    "path": episode.source.path,
                    "format": episode.source.format,
                    "sha256": episode.source.sha256,
                    "key": episode.source.key,
                },
                "dropped_frames": dict(episode.sync.dropped),
                "run": self.run_id,
            }
        )
        self.summary.episodes += 1
        self.summary.frames += episode.length
        self.summary.segments += len(episode.segments)
        self.summary.sequences.setdefault(episode.task, [name for _, name in assigned])
        if len(self.entries) >= self.config.pipeline.flush_every:
            self.flush()
        return assigned

    def flush(self) -> None:
        """Write the open parts, commit the skill base, then the manifest (the commit point)."""
        if not self.entries:
            return
        assert self.manifest.layout is not None
        target = schema(self.manifest.layout)
        where: dict[str, tuple[str, int]] = {}
        for task in sorted(self.pending, key=self.manifest.tasks.index):
            path = part_path(self.out, task, self.manifest.next_part(task))
            relative = str(path.relative_to(self.out))
            offset = 0
            for rows in self.pending[task]:
                where[rows.episode_id] = (relative, offset)
                offset += int(rows.timestamps.shape[0])
            count = write_part(path, self.pending[task], target)
            self.manifest.parts[relative] = {
                "rows": count,
                "episodes": len(self.pending[task]),
                "sha256": _sha256(path),
                "run": self.run_id,
            }
        for entry in self.entries:
            file, start = where[entry["episode_id"]]
            entry["file"], entry["rows"] = file, [start, start + entry["frames"]]
        base = self.session.commit()
        save(base, self.out / SKILLBASE_COPY)
        text = dumps(base)
        self.manifest.skillbase = {
            "version": base.version,
            "sha256": hashlib.sha256(text.encode()).hexdigest(),
            "skills": len(base.skills),
        }
        self.manifest.episodes.extend(self.entries)
        self.manifest.runs[-1]["episodes_added"] = (
            self.manifest.runs[-1].get("episodes_added", 0) + len(self.entries)
        )
        save_manifest(self.manifest, self.out)
        self.pending, self.entries = {}, []


def annotate(
    inputs: Path,
    out: Path,
    config: AnnotateConfig,
    *,
    skill_base: Path | None = None,
    resume: bool = False,
    preview: Path | None = None,
    progress: bool = True,
    on_skip: Callable[[str], None] | None = None,
) -> RunSummary:
    """Annotate every demo under `inputs` into the shards folder `out` (see module docstring).

    skill_base: the versioned JSON skill base to grow (default: `out/skillbase.json`).
    resume: continue the interrupted last run (its config is reused; the rest is kept).
    """
    started = time.perf_counter()
    out.mkdir(parents=True, exist_ok=True)
    manifest = load_manifest(out)
    interrupted = manifest.interrupted_run()
    if interrupted and not resume:
        raise AnnotateError(
            f"{out}: run {interrupted['run']} was interrupted; pass --resume to finish it"
        )
    if resume and not interrupted:
        raise AnnotateError(f"{out}: no interrupted run to resume")
    _remove_leftovers(out, manifest)
    base_path = skill_base or out / SKILLBASE_COPY
    if interrupted:
        run_id = str(interrupted["run"])
    else:
        run_id = f"run-{len(manifest.runs):04d}-{uuid.uuid4().hex[:8]}"
        manifest.runs.append(
            {
                "run": run_id,
                "inputs": str(inputs),
                "config": config.to_json(),
                "skillbase_path": str(base_path),
                "started": _now(),
                "finished": None,
            }
        )
        save_manifest(manifest, out)
    summary = RunSummary(run=run_id)
    paths = [str(p) for p in iter_inputs(inputs)]
    skip = manifest.episode_ids()
    with open_session(base_path, run=run_id) as session:
        run = _Run(out, manifest, config, run_id, session, summary)
        pipe = config.pipeline
        results = ordered_map(
            prepare_input, paths, config, skip,
            workers=pipe.workers, executor=pipe.executor, ray_address=pipe.ray_address,
        )
        bar = tqdm(total=len(paths), desc="annotate", unit="input", disable=not progress)
        try:
            for prepared in results:
                summary.duplicates += prepared.known
                for episode in prepared.episodes:
                    assigned = run.add(episode)
                    if preview is not None:
                        write_preview(episode, assigned, preview)
                if prepared.error is not None:
                    if not pipe.skip_bad:
                        raise AnnotateError(prepared.error)
                    summary.skipped.append({"path": prepared.path, "reason": prepared.error})
                    if on_skip:
                        on_skip(prepared.error)
                bar.update(1)
            run.flush()
        finally:
            bar.close()
        manifest.runs[-1]["finished"] = _now()
        manifest.runs[-1]["skipped"] = summary.skipped
        manifest.runs[-1]["skillbase_version"] = session.base.version
        if base_path != out / SKILLBASE_COPY:
            save(session.base, out / SKILLBASE_COPY)
        save_manifest(manifest, out)
    summary.seconds = time.perf_counter() - started
    return summary
