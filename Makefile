# Every target first runs tools/bootstrap.py, which sets up .venv from nothing and is a no-op
# when nothing changed.
VENV := .venv
PY := $(VENV)/bin/python
BOOTSTRAP := python3 tools/bootstrap.py
ARGS ?=

.PHONY: setup run test faults lint docs bench clean

setup:
	@$(BOOTSTRAP)

run: setup
	$(VENV)/bin/prefmpc run $(ARGS)

test:
	@python3 tools/check_browser.py
	@$(BOOTSTRAP)
	$(PY) -m pytest $(ARGS)

faults: setup
	$(PY) -m pytest tests/faults $(ARGS)

lint: setup
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .
	$(VENV)/bin/lint-imports
	$(VENV)/bin/mypy

# The documentation site, warnings as errors (make test builds it too: tests/test_docs_build.py).
docs: setup
	$(PY) -m sphinx -W --keep-going -b html docs docs/_build/html

bench: setup
	$(PY) bench/run.py $(ARGS)

clean:
	rm -rf $(VENV) ros2_ws/build ros2_ws/install ros2_ws/log docs/_build
