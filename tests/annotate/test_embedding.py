"""`annotate.embedding`: the local sentence embedder, the `match` settings, matching with it."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("torch")
transformers = pytest.importorskip("transformers")
tokenizers = pytest.importorskip("tokenizers")

from annotate.config import MatchConfig, resolve_config  # noqa: E402
from annotate.embedding import SentenceEmbedder, load_embedder  # noqa: E402
from annotate.errors import AnnotateError  # noqa: E402
from skillbase import SkillBase, open_session  # noqa: E402

WORDS = [
    "grasp", "the", "bowl", "lift", "cube", "place", "on", "plate", "open", "drawer", "push",
    "button", "move", "to",
]


@pytest.fixture(scope="module")
def model_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A tiny random BERT and a word-level tokenizer, saved like a sentence-embedding model."""
    import torch
    from tokenizers import Tokenizer, models, pre_tokenizers

    special = ["[PAD]", "[UNK]", "[CLS]", "[SEP]", "[MASK]"]
    vocab = {token: i for i, token in enumerate(special + WORDS)}
    core = Tokenizer(models.WordLevel(vocab=vocab, unk_token="[UNK]"))
    core.pre_tokenizer = pre_tokenizers.Whitespace()
    tokenizer = transformers.PreTrainedTokenizerFast(
        tokenizer_object=core, unk_token="[UNK]", pad_token="[PAD]", cls_token="[CLS]",
        sep_token="[SEP]", mask_token="[MASK]", model_max_length=32,
    )
    torch.manual_seed(0)
    config = transformers.BertConfig(
        vocab_size=100, hidden_size=32, num_hidden_layers=1, num_attention_heads=2,
        intermediate_size=64, max_position_embeddings=64,
    )
    path = tmp_path_factory.mktemp("embedder") / "tiny-bert"
    transformers.BertModel(config).save_pretrained(path)
    tokenizer.save_pretrained(path)
    return path


@pytest.fixture(autouse=True)
def _offline(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    monkeypatch.setenv("TRANSFORMERS_OFFLINE", "1")


def test_embeddings_are_unit_rows_and_deterministic(model_dir: Path) -> None:
    embedder = load_embedder(model_dir)
    assert isinstance(embedder, SentenceEmbedder)
    texts = ["grasp the bowl", "lift cube", "grasp the bowl", "open drawer push button"]
    vectors = embedder.embed(texts)
    assert vectors.shape == (4, 32)
    np.testing.assert_allclose(np.linalg.norm(vectors, axis=1), 1.0, atol=1e-5)
    np.testing.assert_array_equal(vectors[0], vectors[2])
    # padding in a batch does not change a text's vector (mean over the attention mask only)
    np.testing.assert_allclose(embedder.embed(["lift cube"])[0], vectors[1], atol=1e-5)
    assert embedder.embed([]).shape == (0, 32)


def test_no_path_means_names_only() -> None:
    assert load_embedder(None) is None


def test_missing_or_broken_folder_is_one_line(tmp_path: Path) -> None:
    missing = tmp_path / "no-such-model"
    with pytest.raises(AnnotateError) as info:
        load_embedder(missing)
    assert str(missing) in str(info.value) and "\n" not in str(info.value)
    broken = tmp_path / "broken"
    broken.mkdir()
    (broken / "config.json").write_text("{not json", encoding="utf-8")
    with pytest.raises(AnnotateError) as info:
        load_embedder(broken)
    assert str(broken) in str(info.value) and "\n" not in str(info.value)


def test_match_settings_from_yaml(tmp_path: Path, model_dir: Path) -> None:
    path = tmp_path / "config.yaml"
    path.write_text(f"match: {{embedder_path: {model_dir}, threshold: 0.9}}\n", encoding="utf-8")
    config = resolve_config(path)
    assert config.match == MatchConfig(embedder_path=model_dir, threshold=0.9)
    assert config.to_json()["match"] == {"embedder_path": str(model_dir), "threshold": 0.9}
    assert config.output_settings()["match"]["threshold"] == 0.9
    assert resolve_config(path, {"match": {"threshold": 0.7}}).match.threshold == 0.7
    assert resolve_config(None).match == MatchConfig()
    for bad in ("0", "1.5", "-0.2", "high"):
        path.write_text(f"match: {{threshold: {bad}}}\n", encoding="utf-8")
        with pytest.raises(AnnotateError) as info:
            resolve_config(path)
        assert "threshold" in str(info.value) and "\n" not in str(info.value)


def test_session_with_embedder_reuses_skills_across_runs(tmp_path: Path, model_dir: Path) -> None:
    embedder = load_embedder(model_dir)
    base = tmp_path / "skillbase.json"
    with open_session(base, run="run-1", embedder=embedder, threshold=0.9) as session:
        first = session.match_or_add("grasp the bowl", task="t", episode="e0")
        assert first.added
        session.commit()
    with open_session(base, run="run-2", embedder=embedder, threshold=0.9) as session:
        again = session.match_or_add("Grasp the bowl.", task="t", episode="e1")
        assert not again.added and again.matched_by == "name"
        assert again.skill.id == first.skill.id
        # an unknown name consults the embedder and reports the best similarity
        other = session.match_or_add("open drawer", task="t", episode="e1")
        assert other.matched_by in ("embedding", "new") and other.score is not None
        session.commit()
    from skillbase import load

    loaded: SkillBase = load(base)
    assert loaded.version == 2
