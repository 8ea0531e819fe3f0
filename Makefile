# ma-slam: two commands for a newcomer.
#   make demo   set up .venv and run the main job on an embedded default
#   make test   set up .venv, lint, and run the test suite
VENV ?= .venv
PY := $(VENV)/bin/python
PYTEST_ARGS ?=

.PHONY: setup demo test lint format bench clean

setup:
	@bash .ci/setup.sh

demo: setup
	@$(VENV)/bin/maslam demo --out runs/demo

lint: setup
	@$(VENV)/bin/ruff check .
	@$(VENV)/bin/ruff format --check .

format: setup
	@$(VENV)/bin/ruff format .
	@$(VENV)/bin/ruff check --fix .

# pytest exits 5 when nothing was collected: treat that as a failure, not green.
test: lint
	@$(PY) -m pytest $(PYTEST_ARGS); rc=$$?; \
	if [ $$rc -eq 5 ]; then echo "error: no tests were collected" >&2; exit 1; fi; exit $$rc

clean:
	rm -rf build dist *.egg-info runs
