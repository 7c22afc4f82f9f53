"""The grounder for a local Qwen2-VL / Qwen2.5-VL (or similar) model directory, via transformers.

Loaded lazily on the first segment with `local_files_only=True` (never the network), prompted
with the chat template and the key frames, answered by greedy generation, read like the openai
grounder's answers, with the same cache and fallback. One generation at a time: a GPU holds one
model and batching images of different sizes buys little for a few segments per episode.

Without torchvision, transformers cannot build Qwen2-VL's full processor (its video processor
needs torchvision); the tokenizer, the image processor and the chat template are then put
together here, expanding each image placeholder to the image's number of vision tokens as the
full processor does.
"""

from __future__ import annotations

import hashlib
import inspect
import json
import logging
import threading
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from annotate.grounding.base import Candidate, GroundingConfig, KnownSkill, SegmentView, Source
from annotate.grounding.cache import ResponseCache, cache_key
from annotate.grounding.errors import GroundingError, InvalidAnswer
from annotate.grounding.prompt import Answer, check_prompt_version, parse_answer, prompt_texts
from annotate.grounding.stub import StubGrounder

__all__ = ["TransformersGrounder", "model_identity"]

logger = logging.getLogger(__name__)

_SAMPLE_BYTES = 1 << 20


def model_identity(path: Path) -> str:
    """A digest that tells model directories apart without reading gigabytes: the config and,
    per weight file, its name, size and first and last MiB (fine-tunes differ there)."""
    digest = hashlib.sha256()
    for name in ("config.json", "generation_config.json", "preprocessor_config.json"):
        if (path / name).is_file():
            digest.update(name.encode() + (path / name).read_bytes())
    for weights in sorted(p for p in path.iterdir() if p.suffix in (".safetensors", ".bin")):
        size = weights.stat().st_size
        digest.update(f"{weights.name}|{size}|".encode())
        with weights.open("rb") as handle:
            digest.update(handle.read(_SAMPLE_BYTES))
            handle.seek(max(0, size - _SAMPLE_BYTES))
            digest.update(handle.read(_SAMPLE_BYTES))
    return digest.hexdigest()


def _chat_template(path: Path) -> str | None:
    """The processor's chat template saved beside the model, if any."""
    if (path / "chat_template.jinja").is_file():
        return (path / "chat_template.jinja").read_text(encoding="utf-8")
    if (path / "chat_template.json").is_file():
        value = json.loads((path / "chat_template.json").read_text(encoding="utf-8"))
        return value.get("chat_template") if isinstance(value, dict) else None
    return None


class _ImageTextProcessor:
    """Tokenizer + image processor + chat template, for when AutoProcessor cannot be built."""

    def __init__(self, tokenizer: Any, image_processor: Any, template: str | None,
                 image_token: str) -> None:
        self.tokenizer = tokenizer
        self.image_processor = image_processor
        self.template = template
        self.image_token = image_token

    def apply_chat_template(self, messages: list[dict[str, Any]], **kwargs: Any) -> str:
        return str(self.tokenizer.apply_chat_template(messages, chat_template=self.template,
                                                      **kwargs))

    def __call__(self, *, text: list[str], images: list[Any] | None, return_tensors: str) -> Any:
        if not images:
            return self.tokenizer(text, return_tensors=return_tensors)
        vision = self.image_processor(images=images, return_tensors=return_tensors)
        merge = int(getattr(self.image_processor, "merge_size", 1)) ** 2
        counts = [int(grid.prod()) // merge for grid in vision["image_grid_thw"]]
        expanded = []
        for prompt in text:  # one placeholder per image, in order
            pieces = prompt.split(self.image_token)
            if len(pieces) - 1 != len(counts):
                raise GroundingError(f"the chat template placed {len(pieces) - 1} image "
                                     f"placeholder(s) for {len(counts)} image(s)")
            out = pieces[0]
            for count, piece in zip(counts, pieces[1:], strict=True):
                out += self.image_token * count + piece
            expanded.append(out)
        encoded = self.tokenizer(expanded, return_tensors=return_tensors)
        encoded.update(vision)
        image_id = self.tokenizer.convert_tokens_to_ids(self.image_token)
        encoded["mm_token_type_ids"] = (encoded["input_ids"] == image_id).int()
        return encoded


class TransformersGrounder:
    """Grounds segments with a local VLM (see the module docstring)."""

    source: Source = "transformers"

    def __init__(self, config: GroundingConfig) -> None:
        if config.model_path is None:
            raise GroundingError("transformers grounder: set model_path to a local model "
                                 "directory")
        path = config.model_path.expanduser()
        if not (path / "config.json").is_file():
            raise GroundingError(f"transformers grounder: {path} is not a model directory "
                                 f"(no config.json)")
        check_prompt_version(config.prompt_version)
        self.config = config
        self.path = path
        self._identity = model_identity(path)
        self._cache = ResponseCache(config.cache_dir) if config.cache_dir is not None else None
        self._stub = StubGrounder(source="fallback", skill_names=config.skill_names)
        self._lock = threading.Lock()
        self._loaded: tuple[Any, Any, str] | None = None
        self.generations = 0  # how many times the model ran (cache hits run none)

    def _load(self) -> tuple[Any, Any, str]:
        """(model, processor, device), loaded on first use."""
        if self._loaded is not None:
            return self._loaded
        try:
            import torch
            import transformers
        except ImportError as err:
            raise GroundingError(f"the transformers grounder needs transformers and torch "
                                 f"installed: {err}") from None
        classes = ("AutoModelForImageTextToText", "AutoModelForVision2Seq",
                   "Qwen2VLForConditionalGeneration")
        model_class = next(getattr(transformers, n) for n in classes if hasattr(transformers, n))
        major = int(transformers.__version__.split(".")[0])
        dtype_kw = "dtype" if major >= 5 else "torch_dtype"  # renamed in transformers 5
        device = self.config.device or ("cuda" if torch.cuda.is_available() else "cpu")
        try:
            model = model_class.from_pretrained(self.path, local_files_only=True,
                                                **{dtype_kw: "auto"})
            model = model.to(device).eval()
            processor = self._processor(transformers, model)
        except Exception as err:  # loading fails in many library-specific ways: translate all
            reason = " ".join(str(err).split())[:300]
            raise GroundingError(f"transformers grounder: cannot load {self.path}: "
                                 f"{type(err).__name__}: {reason}") from None
        self._loaded = (model, processor, device)
        return self._loaded

    def _processor(self, transformers: Any, model: Any) -> Any:
        try:
            return transformers.AutoProcessor.from_pretrained(self.path, local_files_only=True)
        except (ImportError, OSError, ValueError, TypeError, AttributeError) as err:
            logger.info("AutoProcessor unavailable for %s (%s); using tokenizer + image "
                        "processor", self.path, " ".join(str(err).split())[:120])
        tokenizer = transformers.AutoTokenizer.from_pretrained(self.path, local_files_only=True)
        images = transformers.AutoImageProcessor.from_pretrained(self.path, local_files_only=True)
        image_id = getattr(model.config, "image_token_id", None)
        token = (tokenizer.convert_ids_to_tokens(image_id) if image_id is not None
                 else "<|image_pad|>")
        template = _chat_template(self.path) or tokenizer.chat_template
        return _ImageTextProcessor(tokenizer, images, template, token)

    def _generate(self, system: str, user: str, view: SegmentView) -> str:
        import torch
        from PIL import Image

        model, processor, device = self._load()
        images = [Image.fromarray(frame) for frame in view.key_frames]
        content = [*({"type": "image"} for _ in images), {"type": "text", "text": user}]
        messages = [{"role": "system", "content": system}, {"role": "user", "content": content}]
        prompt = processor.apply_chat_template(messages, tokenize=False,
                                               add_generation_prompt=True)
        inputs = processor(text=[prompt], images=images or None, return_tensors="pt")
        accepted = inspect.signature(model.forward).parameters
        inputs = {k: v.to(device) for k, v in inputs.items() if k in accepted or k == "input_ids"}
        tokenizer = getattr(processor, "tokenizer", processor)
        sample = self.config.temperature > 0
        options: dict[str, Any] = {"max_new_tokens": self.config.max_new_tokens,
                                   "do_sample": sample,
                                   "pad_token_id": tokenizer.pad_token_id or tokenizer.eos_token_id}
        if sample:
            options["temperature"] = self.config.temperature
        with torch.inference_mode():
            output = model.generate(**inputs, **options)
        self.generations += 1
        new_tokens = output[:, inputs["input_ids"].shape[1]:]
        return str(tokenizer.batch_decode(new_tokens, skip_special_tokens=True)[0])

    def _answer(self, system: str, user: str, view: SegmentView,
                skills: Sequence[KnownSkill]) -> Answer:
        # Greedy decoding repeats itself: only sampling makes a retry worth it.
        attempts = self.config.retries + 1 if self.config.temperature > 0 else 1
        reason = ""
        for _ in range(attempts):
            try:
                return parse_answer(self._generate(system, user, view), skills)
            except InvalidAnswer as err:
                reason = f"invalid answer: {err}"
            except RuntimeError as err:  # e.g. out of memory on a large image
                reason = f"generation failed: {' '.join(str(err).split())[:200]}"
        raise GroundingError(f"no valid answer after {attempts} attempt(s): {reason}")

    def ground(self, view: SegmentView, skills: Sequence[KnownSkill]) -> Candidate:
        """A candidate from the model (or the cache); on failure, the configured fallback."""
        system, user = prompt_texts(view, skills, self.config.prompt_version)
        key = cache_key({"grounder": "transformers", "model": self._identity,
                         "prompt_version": self.config.prompt_version, "system": system,
                         "user": user, "max_new_tokens": self.config.max_new_tokens,
                         "temperature": self.config.temperature}, view.key_frames)
        cached = self._cache.get(key) if self._cache is not None else None
        if cached is not None:
            return Candidate(cached.name, cached.description, cached.existing_id, self.source)
        with self._lock:
            self._load()  # a model that cannot load is a settings error: never a fallback
            try:
                answer = self._answer(system, user, view, skills)
            except GroundingError as err:
                message = (f"transformers grounder ({self.path}): episode {view.episode_id} "
                           f"segment {view.segment_index}: {err}")
                if self.config.fallback == "fail":
                    raise GroundingError(message) from None
                logger.warning("%s; named by the stub instead", message)
                return self._stub.ground(view, skills)
        if self._cache is not None:
            self._cache.put(key, answer, {"grounder": "transformers", "model": str(self.path),
                                          "prompt_version": self.config.prompt_version})
        return Candidate(answer.name, answer.description, answer.existing_id, self.source)

    def ground_many(
        self, views: Sequence[SegmentView], skills: Sequence[KnownSkill]
    ) -> list[Candidate]:
        """Candidates in the order of `views`, one generation at a time."""
        return [self.ground(view, skills) for view in views]
