# Two commands on a fresh machine with Python 3.11: `make demo` and `make test`.
# Each creates .venv with the pinned dependencies when it is missing or out of date: the
# runtime, every optional extra (requirements-<extra>.txt) and the test tools.
PYTHON ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
ARGS ?=
# test processes (pytest-xdist; each its own ROS domain, test/conftest.py); 0 runs in one
TEST_WORKERS ?= 2

.PHONY: venv demo test test-fast lint bench experiment-maze experiment-lander clean

venv: $(STAMP)

$(STAMP): $(wildcard requirements*.txt) constraints.txt scripts/bootstrap_venv.sh
	scripts/bootstrap_venv.sh $(PYTHON) $(VENV)
	touch $(STAMP)

demo: $(STAMP)
	scripts/with_local_ros.sh $(BIN)/python -m selfstab_ros.cli demo $(ARGS)

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/mypy

# every tier (unit, process, slow: test/conftest.py), as CI runs it
test: lint
	scripts/with_local_ros.sh $(BIN)/python -m pytest -n $(TEST_WORKERS) --dist loadfile $(ARGS)

# the unit tier: in-process tests only, under a minute
test-fast: $(STAMP)
	scripts/with_local_ros.sh $(BIN)/python -m pytest -n $(TEST_WORKERS) --dist load -m unit $(ARGS)

bench: $(STAMP)
	scripts/with_local_ros.sh $(BIN)/python -m selfstab_ros.cli bench all $(ARGS)

experiment-maze: $(STAMP)
	$(BIN)/python -m selfstab_ros.cli experiment maze $(ARGS)

experiment-lander: $(STAMP)
	$(BIN)/python -m selfstab_ros.cli experiment lander $(ARGS)

clean:
	rm -rf $(VENV) build install log .pytest_cache .mypy_cache .ruff_cache
