"""One `sce-annotate` run: inputs -> Phase 1 (workers) -> Phase 2 in stream order -> shards.

Reading, segmentation and encoding run in parallel (`annotate.executor`); grounding and the
skill base update run in the main process in demonstration-stream order, so the skill base and
the shards do not depend on the number of workers. Every `flush_every` episodes the open parts
are written, the skill base is committed and the manifest is saved, in that order: a kill at any
point loses at most the episodes since the last flush, and `--resume` redoes exactly those.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import os
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tqdm import tqdm

from annotate.config import AnnotateConfig
from annotate.embedding import load_embedder
from annotate.errors import AnnotateError
from annotate.executor import ordered_map
from annotate.grounding import KnownSkill, get_grounder, ground_all
from annotate.layout_check import misfits
from annotate.merging import merge_same_skill
from annotate.prepare import PreparedEpisode, prepare_input
from annotate.preview import write_preview
from annotate.readers.detect import iter_inputs
from annotate.rollback import close_failed_run, interrupted_message, remove_if_untouched
from contract import ContractError
from contract.layout import Layout
from contract.manifest import (
    MANIFEST,
    SKILLBASE_COPY,
    EpisodeRecord,
    Manifest,
    PartRecord,
    RunRecord,
    SkillBaseRecord,
    SourceRecord,
    load_or_new,
    save_manifest,
)
from contract.schema import DATA_DIR, part_path, schema
from contract.writer import EpisodeRows, write_part
from skillbase import (
    LockTimeoutError,
    SkillBase,
    SkillBaseError,
    dumps,
    locked,
    open_session,
    save,
    utc_now,
)


@dataclass
class RunSummary:
    """What a run did, for the closing table."""

    run: str
    episodes: int = 0
    frames: int = 0
    segments: int = 0  # in the shards, after merging adjacent segments of one skill
    phase1_segments: int = 0  # as Phase 1 cut them
    gripper_sources: dict[str, int] = field(default_factory=dict)  # source -> episodes
    sync_warnings: dict[str, int] = field(default_factory=dict)  # input path -> warnings
    demo_seconds: float = 0.0  # the episodes' duration (span plus one frame period)
    skills_added: int = 0
    skills_reused: int = 0  # segments in the shards assigned to a skill that existed before
    skipped: list[dict[str, str]] = field(default_factory=list)
    duplicates: int = 0
    sequences: dict[str, list[str]] = field(default_factory=dict)  # task -> first episode's skills
    seconds: float = 0.0


def _now() -> str:
    return utc_now()  # honours SOURCE_DATE_EPOCH, like the skill base's stamps


def _run_id(number: int, inputs: Path, config: AnnotateConfig) -> str:
    """`run-NNNN-<8 hex>`: random, or under SOURCE_DATE_EPOCH derived from the inputs and the
    settings, so that a reproducible rerun writes the same manifest and skill base history."""
    epoch = os.environ.get("SOURCE_DATE_EPOCH")
    if epoch is None:
        suffix = uuid.uuid4().hex[:8]
    else:
        text = json.dumps([epoch, number, str(inputs), config.output_settings()], sort_keys=True)
        suffix = hashlib.sha256(text.encode()).hexdigest()[:8]
    return f"run-{number:04d}-{suffix}"


def _flat(data: Any, prefix: str = "") -> dict[str, Any]:
    if not isinstance(data, dict):
        return {prefix: data}
    out: dict[str, Any] = {}
    for key, value in data.items():
        out.update(_flat(value, f"{prefix}.{key}" if prefix else str(key)))
    return out


def _check_resume_settings(run: RunRecord, config: AnnotateConfig) -> None:
    """A resumed run must write what the interrupted one would have: same output settings."""
    before = _flat(AnnotateConfig.output_part(run.config))
    now = _flat(config.output_settings())
    changed = sorted(k for k in before.keys() | now.keys() if before.get(k) != now.get(k))
    if changed:
        key = changed[0]
        more = f" (and {len(changed) - 1} more)" if len(changed) > 1 else ""
        raise AnnotateError(
            f"--resume needs the settings of run {run.run}: {key} was {before.get(key)!r}, "
            f"now {now.get(key)!r}{more}; to use the new settings, rerun with --abandon "
            f"instead of --resume (it keeps what run {run.run} committed)"
        )


def _duration(times: Any) -> float:
    """Seconds an episode lasts: its span plus one (mean) frame period."""
    if len(times) < 2:
        return 0.0
    return float(times[-1] - times[0]) * len(times) / (len(times) - 1)


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _remove_leftovers(out: Path, manifest: Manifest) -> None:
    """Parts the manifest does not list (an interrupted flush) and temporary files.

    Call it with the skill base lock held: the copy's temporary file may be the base's own.
    """
    # A kill inside save_manifest or a skill base save leaves their temporary files behind.
    for pattern in (f".{MANIFEST}.tmp-*", f".{SKILLBASE_COPY}.*.tmp"):
        for path in out.glob(pattern):
            path.unlink(missing_ok=True)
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
        self.entries: list[EpisodeRecord] = []
        # Skills this run added in skill base versions the manifest never recorded (a kill
        # between the skill base commit and the manifest): the episodes that added them are
        # redone, and until they are the grounder must not see them, or a resumed run would
        # ask a model other questions than the uninterrupted run (other answers, cache misses).
        committed = manifest.skillbase.version if manifest.skillbase else 0
        self.hidden = {
            skill_id for entry in session.base.history
            if entry.run == run_id and entry.version > committed for skill_id in entry.added
        }

    def layout_for(self, episode: PreparedEpisode) -> Layout:
        layout = Layout(episode.state_names, int(episode.action.shape[1]), tuple(episode.images))
        if self.manifest.layout is None:
            self.manifest.layout = layout
        elif layout != self.manifest.layout:
            raise AnnotateError(self.misfit(episode, layout))
        return layout

    def misfit(self, episode: PreparedEpisode, layout: Layout) -> str:
        """Why an episode's layout cannot join the shards, and the two ways on."""
        assert self.manifest.layout is not None
        ours, theirs = layout.to_json(), self.manifest.layout.to_json()
        differs = ", ".join(k for k in ours if ours[k] != theirs[k])
        # --state eef keeps the action width: it is a way on only where the widths agree.
        eef = (
            "or annotate the whole folder into a new --out with --state eef (eef pose and "
            "gripper only, the cameras named by --cameras), "
            if layout.action_dim == self.manifest.layout.action_dim else ""
        )
        return (
            f"{episode.source.path} episode {episode.source.key}: its layout differs from the "
            f"shards' in {differs} ({ours} against {theirs}); annotate it into another --out, "
            f"{eef}or pass --skip-bad to leave it out"
        )

    def check_layouts(self, episodes: tuple[PreparedEpisode, ...]) -> str | None:
        """The reason an input cannot join the shards (its first misfit episode), or None."""
        for episode in episodes:
            layout = Layout(
                episode.state_names, int(episode.action.shape[1]), tuple(episode.images)
            )
            if self.manifest.layout is not None and layout != self.manifest.layout:
                return self.misfit(episode, layout)
        return None

    def add(self, episode: PreparedEpisode) -> PreparedEpisode:
        """Ground the episode's segments (stream order), assign skills, buffer its rows.

        Returns the episode as the shards hold it: adjacent segments grounded to the same skill
        merged (`annotate.merging`), its `skills` the (skill id, skill name) of each segment.
        """
        self.layout_for(episode)
        known = {s.id: KnownSkill(s.id, s.name, s.description) for s in self.session.skills
                 if s.id not in self.hidden}
        candidates = ground_all(self.grounder, episode.views, list(known.values()))
        assigned: list[tuple[int, str]] = []
        added: set[int] = set()
        for candidate in candidates:
            name, description = candidate.name, candidate.description
            if candidate.existing_id in known:
                name = known[candidate.existing_id].name  # assigned to the named skill
            assignment = self.session.match_or_add(
                name, description, task=episode.task, episode=episode.episode_id, count=False
            )
            self.hidden.discard(assignment.skill.id)
            if assignment.added:
                self.summary.skills_added += 1
                added.add(assignment.skill.id)
            assigned.append((assignment.skill.id, assignment.skill.name))
        phase1 = len(episode.segments)
        segments, skills = merge_same_skill(episode.segments, assigned)
        # The skill base counts the segments the shards hold (one per run of a skill), not
        # Phase 1's pieces of them; the first segment of a skill this episode added is not a reuse.
        for skill_id, _ in skills:
            self.session.count_segments(skill_id)
            if skill_id in added:
                added.discard(skill_id)
            else:
                self.summary.skills_reused += 1
        episode = dataclasses.replace(episode, segments=segments, skills=skills)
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
            segments=segments,
            skills=skills,
        )
        self.pending.setdefault(episode.task, []).append(rows)
        self.entries.append(
            EpisodeRecord(
                episode_id=episode.episode_id,
                episode_index=index,
                task=episode.task,
                task_index=task_index,
                instruction=episode.instruction,
                frames=episode.length,
                file="",  # where the rows are is known when the part is written (`flush`)
                rows=(0, 0),
                segments=len(segments),
                phase1_segments=phase1,
                skills=tuple(skill_id for skill_id, _ in skills),
                gripper_source=episode.gripper_source,
                action=episode.action_source,
                source=SourceRecord(
                    path=episode.source.path,
                    format=episode.source.format,
                    sha256=episode.source.sha256,
                    key=episode.source.key,
                ),
                dropped_frames=dict(episode.sync.dropped),
                sync_warnings=tuple(episode.sync.warnings),
                run=self.run_id,
            )
        )
        self.summary.episodes += 1
        self.summary.frames += episode.length
        self.summary.demo_seconds += _duration(episode.timestamps)
        self.summary.segments += len(segments)
        self.summary.phase1_segments += phase1
        self.summary.gripper_sources[episode.gripper_source] = (
            self.summary.gripper_sources.get(episode.gripper_source, 0) + 1
        )
        self.summary.sync_warnings[episode.source.path] = (
            self.summary.sync_warnings.get(episode.source.path, 0) + len(episode.sync.warnings)
        )
        self.summary.sequences.setdefault(episode.task, [name for _, name in skills])
        if len(self.entries) >= self.config.pipeline.flush_every:
            self.flush()
        return episode

    def write_copy(self, base: SkillBase) -> None:
        """`out/skillbase.json` and the manifest's record of it, always together."""
        copy = self.out / SKILLBASE_COPY
        # When the base is the copy, commit() has written it (unless there was nothing yet).
        if self.session.path.resolve() != copy.resolve() or not copy.exists():
            save(base, copy)
        self.manifest.skillbase = SkillBaseRecord(
            version=base.version,
            sha256=hashlib.sha256(dumps(base).encode()).hexdigest(),
            skills=len(base.skills),
        )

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
            self.manifest.parts[relative] = PartRecord(
                rows=count, episodes=len(self.pending[task]), sha256=_sha256(path), run=self.run_id
            )
        placed = []
        for entry in self.entries:
            file, start = where[entry.episode_id]
            placed.append(
                dataclasses.replace(entry, file=file, rows=(start, start + entry.frames))
            )
        self.write_copy(self.session.commit())
        self.manifest.episodes.extend(placed)
        self.manifest.runs[-1].episodes_added += len(placed)
        save_manifest(self.manifest, self.out)
        self.pending, self.entries = {}, []


def annotate(
    inputs: Path,
    out: Path,
    config: AnnotateConfig,
    *,
    skill_base: Path | None = None,
    resume: bool = False,
    abandon: bool = False,
    preview: Path | None = None,
    progress: bool = True,
    on_skip: Callable[[str], None] | None = None,
) -> RunSummary:
    """Annotate every demo under `inputs` into the shards folder `out` (see module docstring).

    skill_base: the versioned JSON skill base to grow (default: `out/skillbase.json`).
    resume: continue the interrupted last run (same output settings; what it committed is
    kept); with no interrupted run (killed before its first manifest write) a run starts.
    abandon: close an interrupted last run as it stands (its committed episodes stay) and
    start a new one. A run that fails on an error closes itself (`annotate.rollback`): the
    corrected rerun needs neither flag.
    One run at a time per shards folder: a second one fails at once (a file lock).
    """
    if resume and abandon:
        raise AnnotateError("--resume and --abandon exclude each other")
    created = not out.exists()
    out.mkdir(parents=True, exist_ok=True)
    with contextlib.ExitStack() as stack:
        try:
            # A run reads, changes and rewrites the manifest: two at once would lose parts.
            stack.enter_context(locked(out / MANIFEST, timeout=0))
        except LockTimeoutError as err:
            raise AnnotateError(f"{out}: another sce-annotate run is writing it ({err})") from err
        try:
            return _annotate(
                inputs, out, config, skill_base, _Mode(resume, abandon, created), preview,
                progress, on_skip,
            )
        except (AnnotateError, SkillBaseError, OSError):
            if created:  # e.g. the inputs do not exist: no empty folder left behind
                remove_if_untouched(out)
            raise


@dataclass(frozen=True)
class _Mode:
    """How a run treats the folder's last run: resume it, abandon it; whether it made `out`."""

    resume: bool
    abandon: bool
    created: bool


def _annotate(
    inputs: Path,
    out: Path,
    config: AnnotateConfig,
    skill_base: Path | None,
    mode: _Mode,
    preview: Path | None,
    progress: bool,
    on_skip: Callable[[str], None] | None,
) -> RunSummary:
    started = time.perf_counter()
    try:
        manifest = load_or_new(out)
    except ContractError as err:
        raise AnnotateError(str(err)) from err
    interrupted = manifest.interrupted_run()
    if interrupted and mode.abandon:
        interrupted.finished, interrupted.abandoned = _now(), True
        save_manifest(manifest, out)
        interrupted = None
    elif interrupted and not mode.resume:
        raise AnnotateError(interrupted_message(out, interrupted))
    # Work that can fail on the user's input before the run entry exists.
    paths = [str(p) for p in iter_inputs(inputs)]
    unfit = misfits(paths, config, manifest.layout)
    if unfit and not config.pipeline.skip_bad:
        more = f" ({len(unfit)} such inputs)" if len(unfit) > 1 else ""
        raise AnnotateError(unfit[0].reason + more)
    paths = [p for p in paths if p not in {m.path for m in unfit}]
    embedder = load_embedder(config.match.embedder_path)
    base_path = skill_base or out / SKILLBASE_COPY
    if interrupted:
        _check_resume_settings(interrupted, config)
        run_id = interrupted.run
    else:
        run_id = _run_id(len(manifest.runs), inputs, config)
        manifest.runs.append(
            RunRecord(
                run=run_id,
                inputs=str(inputs),
                config=config.to_json(),
                # Relative when it is the folder's own copy: the manifest does not depend on
                # where the folder lives.
                skillbase_path=SKILLBASE_COPY if skill_base is None else str(base_path),
                started=_now(),
                finished=None,
                episodes_added=0,
            )
        )
        save_manifest(manifest, out)
    summary = RunSummary(run=run_id)
    for misfit in unfit:  # --skip-bad: left out before any work
        summary.skipped.append({"path": misfit.path, "reason": misfit.reason})
        if on_skip:
            on_skip(misfit.reason)
    try:
        _work(inputs, out, config, manifest, run_id, base_path, embedder, paths, preview,
              progress, on_skip, summary)
    except (AnnotateError, SkillBaseError, OSError) as err:
        # Closed from the last commit (see annotate.rollback); the skill base session has
        # written nothing since its last commit, and its lock is released by now.
        close_failed_run(out, run_id, " ".join(str(err).split()), summary.skipped,
                         created=mode.created)
        raise
    summary.seconds = time.perf_counter() - started
    return summary


def _work(
    inputs: Path,
    out: Path,
    config: AnnotateConfig,
    manifest: Manifest,
    run_id: str,
    base_path: Path,
    embedder: Any,
    paths: list[str],
    preview: Path | None,
    progress: bool,
    on_skip: Callable[[str], None] | None,
    summary: RunSummary,
) -> None:
    """The run itself, from the skill base lock to the closing manifest."""
    skip = manifest.episode_ids()
    seen = set(skip)  # the workers only know `skip`; copies within this run are caught here
    with open_session(
        base_path, run=run_id, embedder=embedder, threshold=config.match.threshold
    ) as session:
        _remove_leftovers(out, manifest)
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
                # A whole input whose layout cannot join is an unusable input (--skip-bad).
                misfit = run.check_layouts(prepared.episodes)
                if misfit is not None:
                    prepared = dataclasses.replace(prepared, episodes=(), error=misfit)
                for episode in prepared.episodes:
                    if episode.episode_id in seen:  # a copy of an input earlier in this run
                        summary.duplicates += 1
                        continue
                    seen.add(episode.episode_id)
                    annotated = run.add(episode)
                    if preview is not None:
                        write_preview(annotated, annotated.skills, preview)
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
        manifest.runs[-1].finished = _now()
        manifest.runs[-1].skipped = summary.skipped
        manifest.runs[-1].skillbase_version = session.base.version
        # Also when nothing was committed: a shared base may have grown since the last copy.
        run.write_copy(session.base)
        save_manifest(manifest, out)
