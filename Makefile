# Two commands on a fresh machine: `make demo` and `make test`.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
ARGS ?=

.PHONY: demo test test-quick lint bench clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev,plot,dask,integration]'
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/python -m tools.demo $(ARGS)

test: $(STAMP)
	$(BIN)/python -m pytest -q

test-quick: $(STAMP)
	$(BIN)/python -m pytest -q -m "not loopback"

lint: $(STAMP)
	$(BIN)/ruff check companion sitl tools tests
	$(BIN)/ruff format --check companion sitl tools tests

bench: $(STAMP)
	$(BIN)/python -m tools.bench all

clean:
	rm -rf $(VENV) out .pytest_cache
