"""The openai grounder against a real scripted HTTP server on 127.0.0.1, and the answer parser."""

from __future__ import annotations

import base64
import io
import json
import logging
import re
import socket
import threading
import time
from collections.abc import Iterator
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from annotate.grounding import GroundingConfig, GroundingError, KnownSkill, get_grounder
from annotate.grounding.openai import OpenAIGrounder, encode_png
from annotate.grounding.prompt import extract_json, parse_answer, prompt_texts
from tests.annotate.grounding import episode, frames

KEY_ENV = "SCE_TEST_GROUNDING_KEY"
SECRET = "sk-test-5ecret-do-not-leak"
HANG_S = 0.6  # longer than the client timeout below
TIMEOUT_S = 0.2


class Script:
    """What the server does for each request, in order, then `default`; what it saw."""

    def __init__(self, actions: list[str], default: str = "ok") -> None:
        self.actions, self.default = list(actions), default
        self.lock = threading.Lock()
        self.requests = 0
        self.in_flight = self.max_in_flight = 0
        self.auth: list[str | None] = []
        self.bodies: list[dict] = []
        self.paths: list[str] = []

    def take(self, path: str, auth: str | None, body: dict) -> str:
        with self.lock:
            self.requests += 1
            self.paths.append(path)
            self.auth.append(auth)
            self.bodies.append(body)
            self.in_flight += 1
            self.max_in_flight = max(self.max_in_flight, self.in_flight)
            return self.actions.pop(0) if self.actions else self.default

    def done(self) -> None:
        with self.lock:
            self.in_flight -= 1


def _answer_for(body: dict) -> dict:
    """A valid answer naming the segment's number, so the order of answers can be checked."""
    text = body["messages"][1]["content"][-1]["text"]
    number = re.search(r"Segment (\d+)", text).group(1)  # type: ignore[union-attr]
    return {"name": f"skill {number}", "description": "Does a thing.", "existing_id": None}


class Handler(BaseHTTPRequestHandler):
    server: ScriptedServer

    def log_message(self, *args: object) -> None:  # keep the test output clean
        pass

    def _send(self, status: int, payload: bytes) -> None:
        try:
            self.send_response(status)
            self.send_header("Content-Type", "application/json")
            self.send_header("Content-Length", str(len(payload)))
            self.end_headers()
            self.wfile.write(payload)
        except OSError:  # the client gave up (timeout test)
            pass

    def _reply(self, content: str, finish: str = "stop") -> None:
        choice = {"index": 0, "message": {"role": "assistant", "content": content},
                  "finish_reason": finish}
        self._send(200, json.dumps({"id": "x", "object": "chat.completion",
                                    "choices": [choice]}).encode())

    def do_POST(self) -> None:
        body = json.loads(self.rfile.read(int(self.headers["Content-Length"])))
        script = self.server.script
        action = script.take(self.path, self.headers.get("Authorization"), body)
        released = False
        try:
            answer = json.dumps(_answer_for(body))
            if action == "timeout":
                time.sleep(HANG_S)
                self._reply(answer)
            elif action == "500":
                self._send(500, b'{"error": "overloaded"}')
            elif action == "echo400":  # a server that quotes the credential back
                self._send(400, f'{{"error": "bad key {self.headers["Authorization"]}"}}'.encode())
            elif action == "bad_body":
                self._send(200, b"<html>not json")
            elif action == "prose":
                self._reply("The robot grasps the bowl.")
            elif action == "truncated":
                self._reply(answer[:15], finish="length")
            elif action == "fenced":
                self._reply(f"Here you go:\n```json\n{answer}\n```")
            elif action == "think":
                self._reply(f"<think>gripper closes; {{not json}}</think>\n{answer}")
            elif action == "slow":
                time.sleep(0.15)
                # Leave the count before replying: the client frees its slot when the reply
                # arrives, and a loaded machine may run its next request before this thread
                # gets back from writing (seen: 4 in flight under a limit of 3).
                script.done()
                released = True
                self._reply(answer)
            elif action.startswith("json:"):
                self._reply(action[5:])
            else:
                self._reply(answer)
        finally:
            if not released:
                script.done()


class ScriptedServer(ThreadingHTTPServer):
    daemon_threads = True
    script: Script


@pytest.fixture
def server() -> Iterator[ScriptedServer]:
    httpd = ScriptedServer(("127.0.0.1", 0), Handler)
    httpd.script = Script([])
    thread = threading.Thread(target=httpd.serve_forever, kwargs={"poll_interval": 0.05})
    thread.start()
    yield httpd
    httpd.shutdown()
    httpd.server_close()
    thread.join()


@pytest.fixture(autouse=True)
def _env(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(KEY_ENV, SECRET)
    monkeypatch.setenv("no_proxy", "127.0.0.1,localhost")
    monkeypatch.setenv("NO_PROXY", "127.0.0.1,localhost")


def grounder(httpd: ScriptedServer, actions: list[str], default: str = "ok",
             **settings: object) -> OpenAIGrounder:
    httpd.script = Script(actions, default)
    options: dict[str, object] = {"base_url": f"http://127.0.0.1:{httpd.server_port}/v1",
                                  "model": "qwen-vl-test", "api_key_env": KEY_ENV,
                                  "timeout_s": TIMEOUT_S, "retries": 3, "backoff_s": 0.01,
                                  "concurrency": 2, **settings}
    made = get_grounder("openai", GroundingConfig(**options))  # type: ignore[arg-type]
    assert isinstance(made, OpenAIGrounder)
    return made


VIEWS = episode("put the black bowl on the plate", frames=frames(2))


def test_retries_through_every_kind_of_bad_reply(server: ScriptedServer) -> None:
    g = grounder(server, ["timeout", "500", "bad_body", "prose", "truncated", "fenced"],
                 retries=5)
    candidate = g.ground(VIEWS[0], [])
    assert (candidate.name, candidate.source, candidate.existing_id) == ("skill 1", "openai", None)
    assert server.script.requests == 6 == g.requests_sent
    g = grounder(server, ["think"], retries=0)
    assert g.ground(VIEWS[2], []).name == "skill 3"


def test_stub_fallback_after_the_retries(server: ScriptedServer,
                                         caplog: pytest.LogCaptureFixture) -> None:
    g = grounder(server, [], default="500", retries=2, fallback="stub")
    with caplog.at_level(logging.WARNING):
        got = g.ground_many(VIEWS[:2], [KnownSkill(4, "grasp the black bowl")])
    assert [(c.name, c.source, c.existing_id) for c in got] == [
        ("reach the black bowl", "fallback", None), ("grasp the black bowl", "fallback", 4)]
    assert server.script.requests == 6  # 3 attempts per segment
    assert "HTTP 500" in caplog.text and SECRET not in caplog.text
    g = grounder(server, [], default="500", retries=0, fallback="stub", skill_names="action")
    assert [c.name for c in g.ground_many(VIEWS[:2], [])] == ["reach", "grasp"]


def test_fail_raises_one_line(server: ScriptedServer) -> None:
    g = grounder(server, [], default="timeout", retries=1)
    start = time.monotonic()
    with pytest.raises(GroundingError) as caught:
        g.ground(VIEWS[3], [])
    message = str(caught.value)
    assert "\n" not in message and "episode ep0 segment 3" in message
    assert "no valid answer after 2 attempt(s): no reply within 0.2 s" in message
    assert server.script.requests == 2 and time.monotonic() - start < 2.0


def test_client_errors_are_not_retried_and_never_show_the_key(server: ScriptedServer) -> None:
    g = grounder(server, [], default="echo400")
    with pytest.raises(GroundingError) as caught:
        g.ground(VIEWS[0], [])
    assert server.script.requests == 1
    assert "HTTP 400" in str(caught.value) and "***" in str(caught.value)
    for text in (str(caught.value), repr(caught.value), repr(g)):
        assert SECRET not in text
    assert caught.value.__cause__ is None and caught.value.__suppress_context__


def test_unreachable_server_falls_back(monkeypatch: pytest.MonkeyPatch) -> None:
    with socket.socket() as sock:  # a port nobody listens on
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    config = GroundingConfig(grounder="openai", base_url=f"http://127.0.0.1:{port}/v1",
                             timeout_s=TIMEOUT_S, retries=1, backoff_s=0.01, fallback="stub")
    got = get_grounder("openai", config).ground(VIEWS[1], [])
    assert (got.name, got.source) == ("grasp the black bowl", "fallback")
    with pytest.raises(GroundingError, match="cannot connect"):
        get_grounder("openai", GroundingConfig(**{**config.to_dict(), "fallback": "fail",
                                                  "cache_dir": None})).ground(VIEWS[1], [])


def test_concurrency_limit_and_order(server: ScriptedServer) -> None:
    views = episode("pick up the red cube", frames=frames(1)) + episode("pick up the red cube")
    g = grounder(server, [], default="slow", concurrency=3)
    got = g.ground_many(views, [])
    assert [c.name for c in got] == [f"skill {v.segment_index + 1}" for v in views]
    assert server.script.requests == len(views)
    assert server.script.max_in_flight == 3
    # The limit holds for the grounder, not per batch: threads that call it share it.
    g = grounder(server, [], default="slow", concurrency=2)
    threads = [threading.Thread(target=g.ground_many, args=(views[:4], [])) for _ in range(3)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert server.script.requests == 12 and server.script.max_in_flight == 2


def test_cache_makes_a_second_run_send_nothing(server: ScriptedServer, tmp_path: Path) -> None:
    skills = [KnownSkill(0, "reach the bowl", "Move to the bowl.")]
    g = grounder(server, [], cache_dir=tmp_path / "cache")
    first = g.ground_many(VIEWS, skills)
    assert server.script.requests == len(VIEWS)
    again = grounder(server, [], cache_dir=tmp_path / "cache")
    assert again.ground_many(VIEWS, skills) == first
    assert server.script.requests == 0 and again.requests_sent == 0
    # Another skill base, other frames or another model is another question.
    again.ground(VIEWS[0], [*skills, KnownSkill(1, "grasp the bowl")])
    assert server.script.requests == 1
    again.ground(episode("put the black bowl on the plate", frames=frames(2, seed=1))[0], skills)
    assert server.script.requests == 2
    grounder(server, [], cache_dir=tmp_path / "cache", model="other").ground(VIEWS[0], skills)
    assert server.script.requests == 1
    files = list((tmp_path / "cache").rglob("*.json"))
    assert len(files) == len(VIEWS) + 3
    assert not list((tmp_path / "cache").rglob("*.tmp"))


def test_fallbacks_are_not_cached(server: ScriptedServer, tmp_path: Path) -> None:
    g = grounder(server, [], default="500", retries=0, fallback="stub", cache_dir=tmp_path)
    assert g.ground(VIEWS[0], []).source == "fallback"
    g = grounder(server, [], cache_dir=tmp_path)
    assert g.ground(VIEWS[0], []).source == "openai" and server.script.requests == 1


def test_api_key_reaches_the_server_only(server: ScriptedServer, tmp_path: Path,
                                         monkeypatch: pytest.MonkeyPatch) -> None:
    g = grounder(server, [], cache_dir=tmp_path)
    g.ground_many(VIEWS[:3], [])
    assert server.script.auth == [f"Bearer {SECRET}"] * 3
    for path in tmp_path.rglob("*"):
        if path.is_file():
            assert SECRET not in path.read_text()
    monkeypatch.delenv(KEY_ENV)
    grounder(server, []).ground(VIEWS[0], [])
    assert server.script.auth == [None]  # no key, no header (a local vLLM needs none)
    monkeypatch.setenv(KEY_ENV, SECRET + "\nX-Evil: 1")
    with pytest.raises(GroundingError, match="cannot carry") as caught:
        grounder(server, [])
    assert SECRET not in str(caught.value)


def test_request_shape(server: ScriptedServer) -> None:
    grounder(server, []).ground(VIEWS[1], [KnownSkill(0, "reach the bowl", "Move to the bowl.")])
    body = server.script.bodies[0]
    assert server.script.paths == ["/v1/chat/completions"]
    assert body["model"] == "qwen-vl-test" and body["temperature"] == 0.0
    schema = body["response_format"]["json_schema"]["schema"]
    assert body["response_format"]["type"] == "json_schema"
    assert schema["required"] == ["name", "description", "existing_id"]
    system, user = body["messages"]
    assert system["role"] == "system" and user["role"] == "user"
    images = [p for p in user["content"] if p["type"] == "image_url"]
    text = user["content"][-1]["text"]
    assert "put the black bowl on the plate" in text and "0: reach the bowl" in text
    for part, frame in zip(images, VIEWS[1].key_frames, strict=True):
        header, data = part["image_url"]["url"].split(",", 1)
        assert header == "data:image/png;base64"
        decoded = np.asarray(Image.open(io.BytesIO(base64.b64decode(data))).convert("RGB"))
        np.testing.assert_array_equal(decoded, frame)


def test_existing_ids_are_checked(server: ScriptedServer) -> None:
    skills = [KnownSkill(5, "grasp the bowl", "Close the gripper on the bowl.")]
    reuse = 'json:{"name": "grab bowl", "description": "", "existing_id": 5}'
    unknown = 'json:{"name": "lift the bowl", "description": "Up.", "existing_id": 99}'
    by_name = 'json:{"name": "Grasp the bowl.", "description": "x", "existing_id": null}'
    g = grounder(server, [reuse, unknown, by_name])
    got = [g.ground(VIEWS[1], skills) for _ in range(3)]
    assert [(c.name, c.existing_id) for c in got] == [
        ("grasp the bowl", 5), ("lift the bowl", None), ("grasp the bowl", 5)]
    assert got[0].description == "Close the gripper on the bowl."


def test_parser_edge_cases() -> None:
    assert extract_json('```json\n{"a": "}"}\n```') == {"a": "}"}
    assert extract_json('noise {"broken": } then {"name": "x"}') == {"name": "x"}
    assert extract_json("<THINK>{}</THINK> {\"k\": 1}") == {"k": 1}
    for bad in ('<think>still thinking {"name": "x"}', '{"name": "grasp', "no json", "[1, 2]"):
        with pytest.raises(GroundingError):
            extract_json(bad)
    with pytest.raises(GroundingError, match="no name"):
        parse_answer('{"name": "  ", "description": "d", "existing_id": null}', [])
    with pytest.raises(GroundingError, match="longer"):
        parse_answer(json.dumps({"name": "x" * 81, "description": "", "existing_id": None}), [])
    answer = parse_answer('{"name": "Lift  the\\ncube", "existing_id": "3"}', [KnownSkill(3, "z")])
    assert (answer.name, answer.existing_id) == ("z", 3)


def test_prompt_and_settings_checks(server: ScriptedServer) -> None:
    system, user = prompt_texts(VIEWS[1], [], "csg-1")
    assert "skill base is empty" in user and "gripper closes" in user and "JSON" in system
    with pytest.raises(GroundingError, match="unknown prompt version 'v0'; known: csg-1"):
        prompt_texts(VIEWS[1], [], "v0")
    with pytest.raises(GroundingError, match="http") as caught:
        get_grounder("openai", GroundingConfig(base_url="ftp://user:pw@host/v1"))
    assert "pw" not in str(caught.value) and "ftp://host/v1" in str(caught.value)
    for url in ("http:///v1", "http://host:port/v1"):
        with pytest.raises(GroundingError, match="base_url"):
            get_grounder("openai", GroundingConfig(base_url=url))
    assert encode_png(np.zeros((2, 3, 3), np.uint8)).startswith(b"\x89PNG\r\n\x1a\n")
