"""`sce-train`: the stage-by-stage continual-learning trainer with DETE (paper Sec. 3.4-3.5).

Components: `episodes` (the shards through `contract.reader`; nothing here imports `annotate/`),
`stream` (stages, replay, held-out demos), `dataset` (chunks, normalisation, batches), `model/`
(the policy and DETE), `checkpoint`, `offline`, `distributed`. The recipe is `trainer.train`;
`inference.load_policy` serves the evaluator; `cli` is `sce-train`.
"""

from train.config import TrainConfig
from train.errors import TrainError

__all__ = ["TrainConfig", "TrainError"]
