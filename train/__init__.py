"""`sce-train`: the stage-by-stage continual-learning trainer with DETE (to come)."""
