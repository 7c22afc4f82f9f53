# Entry points. `make demo` and `make test` are the README's two commands.
.PHONY: setup setup-libero demo test test-slow bench lint

setup:
	@scripts/setup.sh

# setup plus the optional LIBERO-Goal / LIBERO-Long suites (libero 0.1.1 and its assets).
setup-libero:
	@SCE_EXTRAS=libero scripts/setup.sh

# The main job on the embedded default (params.yaml): the DVC pipeline record -> annotate ->
# train (sequential, er, sce) -> evaluate -> report, then the comparison table.
demo: setup
	PATH="$(CURDIR)/.venv/bin:$$PATH" .venv/bin/dvc repro
	@cat data/report/results.md
	@echo "report: $(CURDIR)/data/report/results.md (plots: data/runs/*/plots/)"

test: setup
	.venv/bin/python -m pytest

# Long measurements: every expert over 50 seeded episodes.
test-slow: setup
	.venv/bin/python -m pytest -m slow

# Every benchmark under bench/; each merges its measured ratios into bench/results.json
# (docs/BENCHMARKS.md). Each script picks its own threads; `--quick` gives a seconds-long run.
bench: setup
	@for script in bench/bench_*.py; do \
		echo "== $$script"; start=$$(date +%s); \
		.venv/bin/python $$script || exit 1; \
		echo "== $$script: $$(( $$(date +%s) - start )) s"; \
	done

# ruff, then mypy: strict on contract/, normal elsewhere ([tool.mypy] in pyproject.toml). The
# default suite runs the same mypy (tests/test_types.py), so CI checks the types too.
lint: setup
	.venv/bin/ruff check .
	.venv/bin/mypy
