# Entry points. `make demo` and `make test` are the README's two commands.
.PHONY: setup demo test test-slow bench lint

setup:
	@scripts/setup.sh

# The main job on the embedded default: record simulated demos, annotate them into shards.
demo: setup
	.venv/bin/sce-sim record --tasks lift,stack,pick-place-can --demos-per-task 3 --format hdf5 --out data/demos
	.venv/bin/sce-annotate data/demos --out data/shards --preview data/previews

test: setup
	.venv/bin/python -m pytest

# Long measurements: every expert over 50 seeded episodes.
test-slow: setup
	.venv/bin/python -m pytest -m slow

# Every benchmark under bench/; each merges its measured ratios into bench/results.json.
bench: setup
	@for script in bench/bench_*.py; do echo "== $$script"; .venv/bin/python $$script || exit 1; done

lint: setup
	.venv/bin/ruff check .
