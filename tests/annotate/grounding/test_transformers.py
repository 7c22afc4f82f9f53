"""The transformers grounder on a tiny randomly initialised Qwen2-VL built here (no download).

The model's text is random, so these tests check the pipeline (load from a local directory,
chat template with images, vision tokens, greedy generation, parsing, fallback, cache) and that
nothing touches the network.
"""

from __future__ import annotations

import socket
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from annotate.grounding import GroundingConfig, GroundingError, KnownSkill, get_grounder
from tests.annotate.grounding import episode, frames

transformers = pytest.importorskip("transformers")
torch = pytest.importorskip("torch")

SPECIAL = ["<|endoftext|>", "<|im_start|>", "<|im_end|>", "<|vision_start|>", "<|vision_end|>",
           "<|image_pad|>", "<|video_pad|>"]
# Qwen2-VL's chat template, reduced to what the grounder sends.
TEMPLATE = (
    "{% for m in messages %}<|im_start|>{{ m['role'] }}\n"
    "{% if m['content'] is string %}{{ m['content'] }}{% else %}{% for c in m['content'] %}"
    "{% if c['type'] == 'image' %}<|vision_start|><|image_pad|><|vision_end|>"
    "{% elif c['type'] == 'text' %}{{ c['text'] }}{% endif %}{% endfor %}{% endif %}"
    "<|im_end|>\n{% endfor %}{% if add_generation_prompt %}<|im_start|>assistant\n{% endif %}"
)
VIEWS = episode("put the black bowl on the plate", frames=frames(2, size=40))


def _no_network(*args: object, **kwargs: object) -> None:
    raise AssertionError("the transformers grounder tried to open a network connection")


@pytest.fixture(scope="module")
def model_dir(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    """A Qwen2-VL with 1 text and 1 vision layer of width 32, a character-level tokenizer."""
    from tokenizers import Tokenizer, decoders, models, pre_tokenizers
    from transformers.models.qwen2_vl.image_processing_pil_qwen2_vl import (
        Qwen2VLImageProcessorPil,
    )

    vocab = {t: i for i, t in enumerate([*SPECIAL, *map(chr, range(32, 127)), "\n"])}
    tok = Tokenizer(models.WordLevel(vocab=vocab, unk_token="<|endoftext|>"))
    tok.pre_tokenizer = pre_tokenizers.Split(pattern="", behavior="isolated")
    tok.decoder = decoders.Fuse()
    tok.add_special_tokens(SPECIAL)
    tokenizer = transformers.PreTrainedTokenizerFast(
        tokenizer_object=tok, eos_token="<|im_end|>", pad_token="<|endoftext|>",
        unk_token="<|endoftext|>")
    tokenizer.chat_template = TEMPLATE
    text = {"vocab_size": len(vocab), "hidden_size": 32, "intermediate_size": 64,
            "num_hidden_layers": 1, "num_attention_heads": 2, "num_key_value_heads": 1,
            "max_position_embeddings": 8192, "pad_token_id": vocab["<|endoftext|>"],
            "bos_token_id": vocab["<|endoftext|>"], "eos_token_id": vocab["<|im_end|>"],
            "rope_parameters": {"rope_type": "default", "mrope_section": [2, 2, 4],
                                "rope_theta": 10000.0}}
    vision = {"depth": 1, "embed_dim": 32, "hidden_size": 32, "num_heads": 2, "mlp_ratio": 2,
              "patch_size": 14, "spatial_merge_size": 2, "temporal_patch_size": 2}
    config = transformers.Qwen2VLConfig(
        text_config=text, vision_config=vision, image_token_id=vocab["<|image_pad|>"],
        video_token_id=vocab["<|video_pad|>"], vision_start_token_id=vocab["<|vision_start|>"],
        vision_end_token_id=vocab["<|vision_end|>"])
    torch.manual_seed(0)
    path = tmp_path_factory.mktemp("tiny-qwen2-vl")
    transformers.Qwen2VLForConditionalGeneration(config).save_pretrained(path)
    tokenizer.save_pretrained(path)
    Qwen2VLImageProcessorPil(min_pixels=28 * 28, max_pixels=56 * 56).save_pretrained(path)
    yield path


@pytest.fixture(autouse=True)
def _offline(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    monkeypatch.setenv("TRANSFORMERS_OFFLINE", "1")
    monkeypatch.setattr(socket.socket, "connect", _no_network)
    monkeypatch.setattr(socket, "create_connection", _no_network)


def _grounder(model_dir: Path, **settings: Any) -> Any:
    config = GroundingConfig(grounder="transformers", model_path=model_dir, max_new_tokens=8,
                             **settings)
    return get_grounder("transformers", config)


def test_random_model_runs_end_to_end_and_falls_back(model_dir: Path) -> None:
    g = _grounder(model_dir, fallback="stub")
    seen: list[dict[str, Any]] = []
    model = g._load()[0]
    real_generate = model.generate

    def spy(**kwargs: Any) -> Any:
        seen.append(kwargs)
        return real_generate(**kwargs)

    model.generate = spy
    got = g.ground_many(VIEWS[:2], [KnownSkill(3, "grasp the black bowl")])
    assert [(c.name, c.source, c.existing_id) for c in got] == [
        ("reach the black bowl", "fallback", None), ("grasp the black bowl", "fallback", 3)]
    assert got[1].existing_id == 3 and g.generations == 2
    # The frames went through the vision tower: one placeholder run per image, greedy decoding.
    inputs = seen[0]
    grid = inputs["image_grid_thw"]
    assert grid.shape == (2, 3) and inputs["do_sample"] is False
    image_tokens = int((inputs["input_ids"] == model.config.image_token_id).sum())
    assert image_tokens == int(grid.prod(dim=1).sum()) // 4
    with pytest.raises(GroundingError, match="invalid answer") as caught:
        _grounder(model_dir, fallback="fail").ground(VIEWS[0], [])
    assert "\n" not in str(caught.value) and "episode ep0 segment 0" in str(caught.value)


def test_a_parsable_answer_is_used_and_cached(model_dir: Path, tmp_path: Path) -> None:
    g = _grounder(model_dir, cache_dir=tmp_path)
    model, processor, _ = g._load()
    real_generate = model.generate
    answer = '<think>hmm</think>```json\n{"name": "Lift the bowl", "existing_id": null}\n```'

    def scripted(**kwargs: Any) -> Any:  # the real model runs; its random text is replaced
        prompt = real_generate(**kwargs)[:, : kwargs["input_ids"].shape[1]]
        ids = processor.tokenizer(answer, return_tensors="pt")["input_ids"]
        return torch.cat([prompt, ids], dim=1)

    model.generate = scripted
    got = g.ground(VIEWS[2], [])
    assert (got.name, got.existing_id, got.source) == ("lift the bowl", None, "transformers")
    again = _grounder(model_dir, cache_dir=tmp_path)
    assert again.ground(VIEWS[2], []) == got and again.generations == 0
    assert again._loaded is None  # a cache hit does not even load the model


def test_bad_model_directories(tmp_path: Path) -> None:
    with pytest.raises(GroundingError, match=r"no config\.json"):
        _grounder(tmp_path)
    (tmp_path / "config.json").write_text('{"model_type": "qwen2_vl"}')
    with pytest.raises(GroundingError, match="cannot load"):
        _grounder(tmp_path, fallback="stub").ground(VIEWS[0], [])
