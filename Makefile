# Entry points. `make demo` and `make test` are the README's two commands.
.PHONY: setup demo test test-slow bench lint

setup:
	@scripts/setup.sh

# The main job on the embedded default: record a small simulated demo set.
demo: setup
	.venv/bin/sce-sim record --tasks lift,stack --demos-per-task 3 --format hdf5 --out data/demos

test: setup
	.venv/bin/python -m pytest

# Long measurements: every expert over 50 seeded episodes.
test-slow: setup
	.venv/bin/python -m pytest -m slow

bench: setup
	.venv/bin/python bench/bench_render.py

lint: setup
	.venv/bin/ruff check .
