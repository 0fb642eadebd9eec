# The two commands of the quick start: `make demo` and `make test`.
# Both create .venv (python3 -m venv) when it is missing and install exactly what
# requirements/dev.lock names (then the project itself, editable, without dependencies),
# so that a fresh clone gets the set that CI tested. `make lock` refreshes the lock on purpose.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
LOCK := requirements/dev.lock
STAMP := $(VENV)/.installed
UV_VERSION := $(shell sed -n 's/^uv==\([0-9.]*\).*/\1/p' $(LOCK))
# Tests marked slow (whole mission campaigns) run in `make test`, not in `make check`.
PYTEST := $(BIN)/python -m pytest -n 2 -q

.PHONY: demo test check lint unit unit-fast refit-check venv lock fresh bench results clean

$(STAMP): pyproject.toml $(LOCK)
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet 'uv==$(UV_VERSION)'
	$(BIN)/uv pip sync --quiet --python $(BIN)/python $(LOCK)
	$(BIN)/uv pip install --quiet --python $(BIN)/python --no-deps --no-build-isolation -e .
	touch $(STAMP)

venv: $(STAMP)

# Refresh the lock on purpose (new releases, a changed dependency range in pyproject.toml);
# then run `make test` and commit both files together.
lock:
	test -x $(BIN)/uv || { test -x $(BIN)/python || $(PYTHON) -m venv $(VENV); $(BIN)/python -m pip install --quiet uv; }
	$(BIN)/uv pip compile --quiet --universal --extra dev --extra backends --extra cluster \
		--upgrade pyproject.toml -o $(LOCK)

demo: $(STAMP)
	$(BIN)/tpqp run bop --out out

lint: $(STAMP)
	$(BIN)/ruff check src tests benchmarks scripts
	$(BIN)/ruff format --check src tests benchmarks scripts
	$(BIN)/mypy src/tpqp
	$(BIN)/lint-imports

unit: $(STAMP)
	$(PYTEST)

unit-fast: $(STAMP)
	$(PYTEST) -m "not slow and not refit"

# The full-precision sphere fits (tpqp.sphere_fitting reproduces the bundled GIRONA 500 sets):
# over 20 minutes, so not in `make test`; run it after a change to the fitting.
refit-check: $(STAMP)
	$(PYTEST) -m refit

# The full suite that CI runs (.ci/run): lint, types, contracts, every test, the notebooks.
test: lint unit

# The edit-test loop: lint plus the tests not marked slow (no mission campaigns, no notebooks).
check: lint unit-fast

# A fresh clone of this working tree in a temporary folder, the README's two commands, timed.
fresh:
	bash scripts/fresh_clone.sh

bench: $(STAMP)
	$(BIN)/python benchmarks/solve_times.py

# docs/results.md from the JSON that the benchmarks and campaigns wrote under results/.
results: $(STAMP)
	$(BIN)/python scripts/write_results.py

clean:
	rm -rf $(VENV) out .pytest_cache .mypy_cache .ruff_cache
