"""The typed config: YAML, overrides, validation, round trip through the run directory."""

from __future__ import annotations

from pathlib import Path

import pytest

from train.config import METHODS, TrainConfig, config_from_dict, dump_config, load_config, override
from train.errors import TrainError


def test_yaml_and_overrides_resolve_to_one_typed_config(tmp_path: Path) -> None:
    path = tmp_path / "c.yaml"
    path.write_text("method: er\noptim: {steps_per_stage: 10, lr: 1}\ndata: {cameras: agentview}\n")
    config = override(load_config(path), ["optim.lr=0.5", "data.chunk=16", "seed=3"])
    assert config.method == "er" and config.seed == 3
    assert config.optim.steps_per_stage == 10 and config.optim.lr == 0.5
    assert isinstance(config.optim.lr, float)
    assert config.data.chunk == 16 and config.data.cameras == ("agentview",)
    assert config_from_dict(__import__("yaml").safe_load(dump_config(config))) == config


@pytest.mark.parametrize(
    "items, message",
    [
        (["optim.nope=1"], "nope"),
        (["method=magic"], "unknown method"),
        (["data.chunk=0"], "chunk"),
        (["model.hidden=30", "model.heads=4"], "divide"),
        (["justtext"], "key=value"),
        (["optim.trainable=decoder"], "adapters\\+language"),
        (["data.bounded_min_std=0"], "bounded_min_std"),
    ],
)
def test_bad_settings_are_rejected(items: list[str], message: str) -> None:
    with pytest.raises(TrainError, match=message):
        override(TrainConfig(), items)


def test_every_method_is_one_preset_and_the_literal_names_them_all() -> None:
    from typing import get_args

    from train.config import Method
    from train.methods import PRESETS

    assert set(get_args(Method)) == set(PRESETS) == set(METHODS)
    assert [m for m, p in PRESETS.items() if not p.replay] == ["sequential", "multitask"]
    assert {m for m, p in PRESETS.items() if p.adapter == "dete"} == {
        "sce", "sce-no-csg", "sce-no-teb", "sce-no-eeb"}
