# The two commands: `make demo` (the main job) and `make test` (the whole suite).
# Both set themselves up on a machine with only Python 3.11 and the package registries.
PYTHON ?= $(shell command -v python3.11 || command -v python3)
# The Blender the suite runs on: 4.5 LTS in .venv (and `make demo`); `make test` then runs the
# Blender tests again on 5.0 in a venv of their own. Each version's bpy pin: requirements-blender-*.
BLENDER ?= 4.5
VENV := $(if $(filter 4.5,$(BLENDER)),.venv,.venv-blender-$(BLENDER))
PY := $(VENV)/bin/python
# Blender 5.1 and later ship numpy 2 (whose repr writes np.float64(...)): modal_core's drive,
# its driver expressions and stored records are tested under it too, with modal_core's other pins.
NUMPY2 := 2.4.4
NUMPY2_VENV := .venv-numpy2
NUMPY2_TESTS := $(addprefix tests/modal_core/,test_drive.py test_presets.py test_timeline.py test_curve_modes.py test_stored.py test_smoothness.py test_joints.py test_strike.py test_once.py test_turns.py test_hold.py test_title_selector.py test_drive_record.py test_tempo.py)
REQUIREMENTS := requirements-core.txt requirements-backend.txt requirements-test.txt requirements-blender-$(BLENDER).txt

# The extension: Blender's own tool (inside the bpy wheel) builds one zip per platform into
# build/, from the wheels that `wheels/.fetched` downloads for Blender's Pythons.
# Its folder is named after the Blender version (bpy/4.5/, bpy/5.0/): whichever bpy is installed.
BLENDER_EXT = $(firstword $(wildcard $(VENV)/lib/python3.11/site-packages/bpy/*/scripts/addons_core/bl_pkg/cli/blender_ext.py))
FETCH := $(PY) -m pip download --quiet --only-binary=:all: --no-deps --dest wheels
# The modal_core pins the extension bundles (numpy is Blender's own, in every version).
COMPILED_PINS = $(shell grep -E '^(scipy|shapely|triangle)==' requirements-core.txt)
PURE_PINS = $(shell grep -E '^(fonttools|threadpoolctl)==' requirements-core.txt)

.PHONY: demo test test-core test-blenders test-blender bench gpu-check extension clean players

$(VENV)/.installed: $(REQUIREMENTS)
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -r requirements-blender-$(BLENDER).txt
	touch $@

# Blender 4.2-5.0 run Python 3.11, Blender 5.1+ Python 3.13; a platform's tags are listed
# oldest-OS-first so the wheel that runs on the most machines wins. Intel Macs end with
# Blender 4.5 LTS (Python 3.11), and triangle's last Intel-Mac wheel is 20230923.
# fonttools travels as its pure-Python wheel (its compiled speed-ups are optional).
# blender_manifest.toml lists exactly these files; tests/blender checks that it does.
wheels/.fetched: requirements-core.txt | $(VENV)/.installed
	rm -rf wheels
	$(FETCH) --python-version 3.11 --platform any $(PURE_PINS)
	for py in 3.11 3.13; do \
	  $(FETCH) --python-version $$py --platform manylinux2014_x86_64 --platform manylinux_2_28_x86_64 $(COMPILED_PINS) && \
	  $(FETCH) --python-version $$py --platform win_amd64 $(COMPILED_PINS) && \
	  $(FETCH) --python-version $$py --platform macosx_11_0_arm64 --platform macosx_12_0_arm64 $(COMPILED_PINS) || exit 1; \
	done
	$(FETCH) --python-version 3.11 --platform macosx_10_9_x86_64 --platform macosx_10_14_x86_64 \
	  $(filter-out triangle==%,$(COMPILED_PINS)) triangle==20230923
	touch $@

extension: wheels/.fetched
	$(PY) $(BLENDER_EXT) validate .
	mkdir -p build
	$(PY) $(BLENDER_EXT) build --split-platforms --source-dir . --output-dir build

demo: extension
	mkdir -p out
	$(PY) -m modal_core gallery --letter K --out out/K_modes.png
	$(PY) -m modal_core parts --out out/parts_dejavu_sans.png
	$(PY) -m modal_core parts --letters abcdefghijklmnopqrstuvwxyz --out out/parts_lowercase.png
	$(PY) -m modal_core parts --letters 0123456789 --out out/parts_digits.png
	$(PY) -m tests.blender.demo --out out
	@echo "demo: open out/K_loop.gif (K, built-in font, Cycles) and out/K_loop.blend in Blender;"
	@echo "      out/title_loop.gif the title Hello, the wave staggered left to right (+ out/title_loop.blend),"
	@echo "      out/strike.gif K struck at frames 1 and 37, ringing down at its own pitches,"
	@echo "      out/hold.gif two F's flapping, the right one with its post held (its arms hinge on it),"
	@echo "      out/once_title.gif the same title entering once, each glyph from its pose to rest, staggered,"
	@echo "      out/range_title.gif Go Now, a Range selector's keyed Offset carrying a flap through it once,"
	@echo "      out/presets_sheet.png shows every preset on K A R S W (built-in font, as Blender plays them),"
	@echo "      out/K_modes.png every mode of K at slider +-1, out/parts_dejavu_sans.png the parts of A-Z"
	@echo "      out/parts_lowercase.png and out/parts_digits.png the parts of a-z and 0-9 (DejaVu Sans)"

# Two lanes at once, one per core (each is mostly one busy process): modal_core and the backend,
# then numpy 2; the Blender tests on 4.5, then on 5.0. Each lane's output is printed whole when it ends,
# with its slowest tests (where the suite's time goes).
test: $(VENV)/.installed $(VENV)/.cluster $(NUMPY2_VENV)/.installed players
	$(MAKE) --no-print-directory -j2 --output-sync=target test-core test-blenders

test-core: $(VENV)/.installed $(VENV)/.cluster $(NUMPY2_VENV)/.installed players
	$(PY) -m pytest tests/modal_core tests/sds_backend tests/test_waits.py -q --durations=15
	$(NUMPY2_VENV)/bin/python -m pytest -q $(NUMPY2_TESTS)

test-blenders: $(VENV)/.installed $(VENV)/.cluster players
	$(PY) -m pytest tests/blender -q --durations=15
	$(if $(filter 4.5,$(BLENDER)),$(MAKE) --no-print-directory test-blender BLENDER=5.0)

# Ray (the batch tests' local cluster, and Blender's Animate from Prompt on one): in each Blender's venv.
$(VENV)/.cluster: requirements-cluster.txt $(VENV)/.installed
	$(PY) -m pip install --quiet -r requirements-cluster.txt
	touch $@

$(NUMPY2_VENV)/.installed: requirements-core.txt requirements-test.txt
	test -x $(NUMPY2_VENV)/bin/python || $(PYTHON) -m venv $(NUMPY2_VENV)
	$(NUMPY2_VENV)/bin/python -m pip install --quiet --upgrade pip
	$(NUMPY2_VENV)/bin/python -m pip install --quiet numpy==$(NUMPY2) $(shell grep -E '^[a-z].*==' requirements-core.txt | grep -v '^numpy==') \
	  $(shell grep -E '^(pytest|hypothesis)==' requirements-test.txt)
	touch $@

# The Blender integration tests alone, on BLENDER (`make test-blender BLENDER=5.0`).
test-blender: $(VENV)/.installed $(VENV)/.cluster players
	$(PY) -m pytest tests/blender -q --durations=15

# The players the export tests hold our files to: Debian's Chromium (installed here when missing and
# root), lottie-web and playwright-core from npm (tests/players); rlottie-python is in requirements-test.txt.
players: tests/players/node_modules/.installed
	test -x /usr/bin/chromium || [ "$$(id -u)" != 0 ] || { apt-get update && apt-get install -y chromium; }
	@test -x /usr/bin/chromium || { echo "the export tests need Debian's chromium: apt-get install -y chromium (as root)"; exit 1; }

tests/players/node_modules/.installed: tests/players/package.json tests/players/package-lock.json
	cd tests/players && npm ci --no-audit --no-fund
	touch $@

bench: extension $(VENV)/.cluster
	$(PY) -m modal_core.tools.bench
	$(PY) -m modal_core.export.bench
	$(PY) -m sds_backend.batch.bench --jobs 4
	$(PY) -m tests.blender.bench
	$(PY) -m tests.blender.bench_title

# A GPU day in one command: the raster benchmark, the full-size SDS step of each prior (ModelScope, Wan 2.1)
# at float16 and bfloat16 (and, with MODEL=folder, a 50-step real-weights job) in one table beside their
# goals; without CUDA the same code on the CPU, smaller (each prior once, narrowed, float32).
gpu-check: $(VENV)/.installed
	$(PY) -m sds_backend.bench gpu-check $(if $(MODEL),--model $(MODEL))

clean:
	rm -rf $(VENV) out build wheels .pytest_cache .hypothesis
