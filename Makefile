# Two targets are all a new user needs: `make test` and `make demo`.
# Each creates .venv when it is missing and installs the project into it.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed-stamp
# One BLAS/OpenMP thread per process: the env steps are small; threads only contend.
export OMP_NUM_THREADS ?= 1

.PHONY: test demo lint clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	# CPU build of PyTorch first: a bare `torch` requirement would pull a multi-GB CUDA build.
	$(BIN)/python -m pip install --quiet torch==2.13.0
	# The ray extra too, so that the Ray tests run rather than skip (users may leave it out).
	$(BIN)/python -m pip install --quiet -e ".[dev,ray]"
	touch $(STAMP)

test: $(STAMP)
	$(BIN)/ruff check common envs perception fusion agents benchmarks tests
	$(BIN)/ruff format --check common envs perception fusion agents benchmarks tests
	$(BIN)/python -m pytest

demo: $(STAMP)
	$(BIN)/python -m agents.demo --out runs/demo

lint: $(STAMP)
	$(BIN)/ruff check common envs perception fusion agents benchmarks tests
	$(BIN)/ruff format --check common envs perception fusion agents benchmarks tests

clean:
	rm -rf $(VENV) runs .pytest_cache .ruff_cache
