# The two commands: `make demo` (the main job) and `make test` (the whole suite).
# Both set themselves up on a machine with only Python 3.11 and the package registries.
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
PY := $(VENV)/bin/python
REQUIREMENTS := requirements-core.txt requirements-backend.txt requirements-dev.txt

.PHONY: demo test bench clean

$(VENV)/.installed: $(REQUIREMENTS)
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -r requirements-dev.txt
	touch $@

demo: $(VENV)/.installed
	mkdir -p out
	$(PY) -m modal_core gallery --letter K --out out/K_modes.png
	$(PY) -m modal_core parts --out out/parts_dejavu_sans.png
	@echo "demo: open out/K_modes.png (every mode of K, both ways) and out/parts_dejavu_sans.png"

test: $(VENV)/.installed
	$(PY) -m pytest tests -q

bench: $(VENV)/.installed
	$(PY) -m modal_core.bench

clean:
	rm -rf $(VENV) out .pytest_cache .hypothesis
