# Two commands: `make demo` and `make test`. Each creates .venv and installs mic-pin into it when needed.
# `make lint` is the static half of `make test` (which checks every argument of the ahead-of-time ticks:
# MIC_PIN_AOT=strict, controllers/aot.py); `make wheel` is the wheel smoke test CI runs (.ci/wheel_smoke.sh).
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.mic-pin-installed
OUT ?= out/demo
# build the native modules at install (mic_pin/native_build.py: the arm update, the plant step; NATIVE=0 skips
# their few minutes)
NATIVE ?= 1
SOURCES := mic_pin controllers tests benchmarks urdf examples setup.py

.PHONY: demo test lint wheel install kernels native clean

$(STAMP): pyproject.toml setup.py
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	MIC_PIN_NATIVE=$(NATIVE) $(PY) -m pip install -q -e ".[dev]"
	touch $(STAMP)

install: $(STAMP)

# the controllers' compiled ticks, ahead of time (controllers/aot_build.py; `make install` builds them too): after
# editing a kernel, until this runs, the controllers compile the ticks just in time
kernels: $(STAMP)
	$(PY) -m controllers.aot_build
	$(PY) -m mic_pin.sim.aot_build

# the native modules, in place (after editing controllers/cpp/arm_batch.cpp, mic_pin/sim/cpp/plant_step.cpp or
# upgrading pin)
native: $(STAMP)
	$(PY) -m mic_pin.native_build

demo: $(STAMP)
	$(VENV)/bin/mic-pin demo --out $(OUT)

lint: $(STAMP)
	$(PY) -m ruff check $(SOURCES)
	$(PY) -m ruff format --check $(SOURCES)
	$(PY) -m mypy
	$(VENV)/bin/lint-imports

test: lint
	bash .ci/kernel_modes.sh $(PY)
	MIC_PIN_AOT=strict $(PY) -m pytest -n 2 --dist loadfile

wheel: $(STAMP)
	bash .ci/wheel_smoke.sh $(PY)

clean:
	rm -rf $(VENV) out build .pytest_cache .mypy_cache .ruff_cache
