"""The grounder for any OpenAI-compatible chat-completions server (vLLM, SGLang, Ollama, ...).

One POST {base_url}/chat/completions per segment: the prompt text and the key frames as PNG data
URLs, a JSON-schema response format, temperature 0. Standard library only. Timeouts, 5xx, lost
connections and unusable answers are retried with exponential backoff; then the configured
fallback applies. At most `concurrency` requests are in flight, however many threads call.
The API key is read from the environment variable the config names, sent as a Bearer header and
kept out of logs, cache files and error messages.
"""

from __future__ import annotations

import base64
import http.client
import json
import logging
import os
import struct
import threading
import time
import urllib.error
import urllib.parse
import urllib.request
import zlib
from collections.abc import Sequence
from concurrent.futures import Future, ThreadPoolExecutor

import numpy as np

from annotate.grounding.base import Candidate, GroundingConfig, KnownSkill, SegmentView
from annotate.grounding.cache import ResponseCache, cache_key
from annotate.grounding.errors import GroundingError, InvalidAnswer
from annotate.grounding.prompt import (
    Answer,
    check_prompt_version,
    parse_answer,
    prompt_texts,
    response_format,
)
from annotate.grounding.stub import StubGrounder

__all__ = ["OpenAIGrounder", "encode_png"]

logger = logging.getLogger(__name__)

_RETRY_STATUS = frozenset({408, 409, 425, 429})
_MAX_BACKOFF_S = 60.0


def encode_png(frame: np.ndarray) -> bytes:
    """An 8-bit RGB PNG of a uint8 (H, W, 3) image (deterministic: fixed zlib level)."""
    height, width = frame.shape[:2]
    rows = np.zeros((height, 1 + width * 3), dtype=np.uint8)  # filter byte 0 per row
    rows[:, 1:] = np.ascontiguousarray(frame, dtype=np.uint8).reshape(height, width * 3)

    def chunk(kind: bytes, data: bytes) -> bytes:
        return (struct.pack(">I", len(data)) + kind + data
                + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF))

    header = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", header)
            + chunk(b"IDAT", zlib.compress(rows.tobytes(), 6)) + chunk(b"IEND", b""))


class _Retry(Exception):
    """A failed attempt worth repeating (timeout, 5xx, lost connection, unusable answer)."""


def _display_url(url: str) -> str:
    """`url` without user:password@ (never shown)."""
    parts = urllib.parse.urlsplit(url)
    netloc = parts.netloc.rsplit("@", 1)[-1]
    return urllib.parse.urlunsplit((parts.scheme, netloc, parts.path, "", ""))


class OpenAIGrounder:
    """Grounds segments with a VLM behind an OpenAI-compatible server (see the module doc)."""

    source = "openai"

    def __init__(self, config: GroundingConfig) -> None:
        parts = urllib.parse.urlsplit(config.base_url)
        try:
            usable = parts.scheme in ("http", "https") and bool(parts.hostname)
            usable = usable and (parts.port is None or parts.port > 0)
        except ValueError:  # a port that is not a number
            usable = False
        if not usable:
            raise GroundingError(f"openai grounder: base_url must be http(s)://host[:port]/..., "
                                 f"got {_display_url(config.base_url)!r}")
        if not config.model.strip():
            raise GroundingError("openai grounder: no model given")
        check_prompt_version(config.prompt_version)
        self.config = config
        self.url = config.base_url.rstrip("/") + "/chat/completions"
        self._where = f"openai grounder ({_display_url(self.url)}, model {config.model})"
        self._api_key = os.environ.get(config.api_key_env, "").strip()
        if any(not (32 < ord(c) < 127) for c in self._api_key):
            # http.client would reject the header with the key in its message.
            raise GroundingError(f"openai grounder: the API key in ${config.api_key_env} holds "
                                 f"characters an HTTP header cannot carry")
        self._slots = threading.BoundedSemaphore(config.concurrency)
        self._cache = ResponseCache(config.cache_dir) if config.cache_dir is not None else None
        self._stub = StubGrounder(source="fallback", skill_names=config.skill_names)
        self.requests_sent = 0  # how many POSTs went out (cache hits send none)
        self._count_lock = threading.Lock()

    def __repr__(self) -> str:  # never show the key
        return f"OpenAIGrounder(url={_display_url(self.url)!r}, model={self.config.model!r})"

    def _scrub(self, text: str) -> str:
        text = " ".join(str(text).split())
        return text.replace(self._api_key, "***") if self._api_key else text

    def _settings(self) -> dict[str, object]:
        return {"model": self.config.model, "temperature": self.config.temperature,
                "max_tokens": self.config.max_new_tokens, "response_format": response_format()}

    def _key(self, view: SegmentView, system: str, user: str) -> str:
        """The cache key: the request's content, with the frames' digests for their PNGs."""
        return cache_key({"grounder": "openai", "prompt_version": self.config.prompt_version,
                          "system": system, "user": user, "image_format": "png",
                          **self._settings()}, view.key_frames)

    def _body(self, view: SegmentView, system: str, user: str) -> dict[str, object]:
        images = [{"type": "image_url", "image_url": {"url": "data:image/png;base64,"
                   + base64.b64encode(encode_png(f)).decode("ascii")}} for f in view.key_frames]
        messages = [{"role": "system", "content": system},
                    {"role": "user", "content": [*images, {"type": "text", "text": user}]}]
        return {**self._settings(), "messages": messages}

    def _error_detail(self, err: urllib.error.HTTPError, limit: int = 4096) -> str:
        """The start of an error reply, scrubbed before it is cut (no half key survives)."""
        try:
            raw = err.read(limit)
        except OSError:
            return ""
        text = raw.decode("utf-8", "replace")
        if len(raw) == limit:  # the cut may split a key: drop what could be its start
            text = text[: -max(len(self._api_key), 1)]
        return self._scrub(text)[:200]

    def _post(self, body: bytes) -> bytes:
        """One POST; raises _Retry for what may pass, GroundingError for what will not."""
        headers = {"Content-Type": "application/json", "Accept": "application/json"}
        if self._api_key:
            headers["Authorization"] = f"Bearer {self._api_key}"
        request = urllib.request.Request(self.url, data=body, headers=headers, method="POST")
        timeout = self.config.timeout_s
        with self._slots:
            with self._count_lock:
                self.requests_sent += 1
            try:
                with urllib.request.urlopen(request, timeout=timeout) as response:
                    return response.read()
            except urllib.error.HTTPError as err:
                message = f"HTTP {err.code}: {self._error_detail(err)}"
                if err.code >= 500 or err.code in _RETRY_STATUS:
                    raise _Retry(message) from None
                raise GroundingError(message) from None
            except TimeoutError:
                raise _Retry(f"no reply within {timeout:g} s") from None
            except urllib.error.URLError as err:
                if isinstance(err.reason, TimeoutError):
                    raise _Retry(f"no reply within {timeout:g} s") from None
                raise _Retry(f"cannot connect: {self._scrub(str(err.reason))}") from None
            except (ConnectionError, http.client.HTTPException) as err:
                raise _Retry(f"connection lost: {type(err).__name__}") from None

    def _answer(self, raw: bytes, skills: Sequence[KnownSkill]) -> Answer:
        """The validated answer in a chat-completions reply; raises _Retry if there is none."""
        try:
            choice = json.loads(raw)["choices"][0]
            content = choice["message"].get("content") or ""
            if isinstance(content, list):  # some servers send content parts
                content = "".join(p.get("text", "") for p in content if isinstance(p, dict))
        except (ValueError, KeyError, IndexError, TypeError, AttributeError):
            raise _Retry("the reply is not a chat completion") from None
        try:
            return parse_answer(str(content), skills)
        except InvalidAnswer as err:
            if choice.get("finish_reason") == "length":
                raise _Retry(f"the answer was cut off at max_new_tokens="
                             f"{self.config.max_new_tokens}") from None
            raise _Retry(f"invalid answer: {self._scrub(str(err))}") from None

    def _request(self, body: dict[str, object], skills: Sequence[KnownSkill]) -> Answer:
        data = json.dumps(body).encode("utf-8")
        attempts = self.config.retries + 1
        reason = ""
        for attempt in range(attempts):
            try:
                return self._answer(self._post(data), skills)
            except _Retry as err:
                reason = str(err)
                if attempt + 1 < attempts:
                    time.sleep(min(self.config.backoff_s * 2**attempt, _MAX_BACKOFF_S))
        raise GroundingError(f"no valid answer after {attempts} attempt(s): {reason}")

    def ground(self, view: SegmentView, skills: Sequence[KnownSkill]) -> Candidate:
        """A candidate from the server (or the cache); on failure, the configured fallback."""
        system, user = prompt_texts(view, skills, self.config.prompt_version)
        key = self._key(view, system, user)
        cached = self._cache.get(key) if self._cache is not None else None
        if cached is not None:  # no image is even encoded
            return Candidate(cached.name, cached.description, cached.existing_id, "openai")
        try:
            answer = self._request(self._body(view, system, user), skills)
        except GroundingError as err:
            message = (f"{self._where}: episode {view.episode_id} segment "
                       f"{view.segment_index}: {self._scrub(str(err))}")
            if self.config.fallback == "fail":
                raise GroundingError(message) from None
            logger.warning("%s; named by the stub instead", message)
            return self._stub.ground(view, skills)
        if self._cache is not None:
            self._cache.put(key, answer, {"grounder": "openai", "model": self.config.model,
                                          "prompt_version": self.config.prompt_version,
                                          "episode_id": view.episode_id,
                                          "segment_index": view.segment_index})
        return Candidate(answer.name, answer.description, answer.existing_id, "openai")

    def ground_many(
        self, views: Sequence[SegmentView], skills: Sequence[KnownSkill]
    ) -> list[Candidate]:
        """Candidates in the order of `views`, at most `concurrency` requests at once.

        With fallback "fail" the first failure (in view order) is raised once the requests
        already sent have finished; requests not yet sent are cancelled.
        """
        if len(views) <= 1 or self.config.concurrency == 1:
            return [self.ground(view, skills) for view in views]
        workers = min(self.config.concurrency, len(views))
        with ThreadPoolExecutor(max_workers=workers, thread_name_prefix="ground") as pool:
            futures: list[Future[Candidate]] = [pool.submit(self.ground, v, skills)
                                                for v in views]
            try:
                return [future.result() for future in futures]
            except BaseException:
                for future in futures:
                    future.cancel()
                raise
