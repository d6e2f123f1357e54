# Every target that runs code calls `setup` first, so on a fresh machine one command is enough.
VENV ?= .venv
PY := $(VENV)/bin/python

.PHONY: setup test test-slow test-lerobot demo bench lint clean

setup:
	@VENV=$(VENV) bash scripts/setup.sh

test: setup
	$(PY) -m pytest -q

test-slow: setup
	$(PY) -m pytest -q -m slow

# Real LeRobot (installed once into .venv-lerobot, or $$LEROBOT_VENV) reads every item of an export.
test-lerobot: setup
	$(PY) -m pytest -q -m lerobot

demo: setup
	$(PY) -m dobbe demo

bench: setup
	$(PY) bench/run_all.py

lint: setup
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache .hypothesis runs
