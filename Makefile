# The two commands: `make demo` (a shipped scene end to end into out/) and `make test`.
# Each sets up what is missing first (scripts/setup.sh is idempotent).
VENV := .venv
PY := $(VENV)/bin/python

.PHONY: setup demo test bench clean
setup:
	@bash scripts/setup.sh

demo: setup
	$(VENV)/bin/volcsg run scenes/drilled_molar.toml -o out

test:
	@bash scripts/setup.sh --tests
	$(PY) -m pytest -q -n auto --maxprocesses=4

bench: setup
	$(PY) benchmarks/sample.py
	$(PY) benchmarks/rbf.py
	$(PY) benchmarks/fill.py
	$(PY) benchmarks/restore.py
	$(PY) benchmarks/volume.py --json docs/volume_benchmark.json
	$(PY) benchmarks/scale.py --ceiling 1024 2048 --json docs/scale_benchmark.json --plot docs/scale.png

clean:
	rm -rf out .pytest_cache build *.egg-info
