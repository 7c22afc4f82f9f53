"""The on-disk contract between the packages (docs/DESIGN.md): what `annotate/` writes and
`train/`, `evaluate/` and `sim/` read back.

A leaf package: it imports pyarrow, numpy and `skillbase` only, never `annotate/`, `train/`,
`evaluate/` or `sim/`, so those packages meet here instead of importing each other.

- `layout`: the row layout of a shards folder and the state-name convention;
- `schema`: the Parquet schema of a part, its version and the folder's paths;
- `manifest`: `manifest.json` as typed records, loaded with a version check;
- `writer`: the shard writer (`sce-annotate` is its only caller);
- `reader`: the shard reader (the trainer, the evaluator and the exporter);
- `frames`: the JPEG frames of a shard as RGB arrays;
- `run_dir`: the run directory a training run writes and evaluation reads;
- `atomic`: write-to-temp-then-rename, for every file a reader must never see half-written;
- `work_dir`: the work folders a DVC stage runs in before its outputs move into place.
"""

from contract.errors import ContractError

__all__ = ["ContractError"]
