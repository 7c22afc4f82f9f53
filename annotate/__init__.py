"""`sce-annotate`: readers, Phase 1 segmentation, Phase 2 grounding, Parquet shards (to come)."""
