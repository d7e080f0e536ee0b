# Two commands: `make demo` and `make test`. Each creates .venv and installs mic-pin into it when needed.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.mic-pin-installed
OUT ?= out/demo

.PHONY: demo test lint install clean

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e ".[dev]"
	touch $(STAMP)

install: $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/mic-pin demo --out $(OUT)

test: $(STAMP)
	$(PY) -m ruff check mic_pin controllers tests benchmarks urdf
	$(PY) -m mypy
	$(PY) -m pytest -n 2 --dist loadfile

lint: $(STAMP)
	$(PY) -m ruff check mic_pin controllers tests benchmarks urdf
	$(PY) -m mypy

clean:
	rm -rf $(VENV) out .pytest_cache .mypy_cache .ruff_cache
