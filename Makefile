# The two commands of the README: `make run` (the main job) and `make test` (the suite).
# Both bootstrap .venv by themselves; `make fmus` builds the FMUs alone.
PYTHON ?= python3
# the commands' Python processes keep their bytecode caches (__pycache__, ignored by git) even where
# the environment says not to write them: the suite starts hundreds of Python processes, and each would
# compile the project's modules again and pytest rewrite every test module again (make test-quick:
# 73 CPU s with PYTHONDONTWRITEBYTECODE=1, 56 without)
unexport PYTHONDONTWRITEBYTECODE
VENV   := .venv
BIN    := $(VENV)/bin
# the package, its C extensions and run-time dependencies; then the test and docs extras
CORE   := $(VENV)/.core
STAMP  := $(VENV)/.installed
FMU_SOURCES := $(wildcard plant/*.py controller/*.py controller/fuzzy/*.py controller/data/* fmus/*.py fmus/native/*/*.[ch] fmus/native/*/*/*.[ch]) \
               plant/dynamics_core.h $(wildcard controller/native/*.c controller/native/*.h) \
               harness/conformance/crosscheck.py LICENSE
FMUS   := fmus/build/ThreeLinkArm.fmu fmus/build/AfcaflController.fmu \
          fmus/build/standalone/ThreeLinkArm.fmu fmus/build/standalone/AfcaflController.fmu \
          fmus/build/standalone/Trajectory.fmu fmus/build/standalone/Disturbance.fmu \
          fmus/build/standalone/AfcaflArm.fmu \
          $(foreach m,ThreeLinkArm AfcaflController Trajectory Disturbance AfcaflArm,fmus/build/fmi3/$(m).fmu)

SSP    := fmus/build/AfcaflArm.ssp
# the Python FMUs' material in the FMI cross-check layout (harness/conformance/crosscheck.py)
CROSSCHECK := fmus/build/cross-check/.written

.PHONY: run test test-quick docs fmus bench clean venv

run: $(FMUS) $(SSP) $(CROSSCHECK)
	$(BIN)/afcafl campaign

# the FMUs build while the test and docs extras install (two jobs: they share nothing)
test:
	$(MAKE) --no-print-directory -j2 fmus venv
	$(BIN)/python -m pytest -q -n 2 tests

# the edit loop: the suite without the tests marked slow (pyproject.toml's markers)
test-quick:
	$(MAKE) --no-print-directory -j2 fmus venv
	$(BIN)/python -m pytest -q -n 2 -m "not slow" tests

# the documentation site into site/ (mkdocs.yml; docs/hooks.py writes the generated pages)
docs: $(STAMP)
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict --site-dir site

fmus: $(FMUS) $(SSP) $(CROSSCHECK)

bench: $(FMUS) $(STAMP)
	$(BIN)/afcafl bench

venv: $(STAMP)

ENSURE_PIP = ( $(BIN)/python -m pip --version >/dev/null 2>&1 || $(BIN)/python -m ensurepip >/dev/null )

# the venv: uv (pinned in constraints.txt) installs the same versions as pip with a quarter of
# its CPU time; pip itself where uv cannot be had. No bytecode at install: the first process
# that imports a module writes its cache (see PYTHONDONTWRITEBYTECODE above), so only what
# runs is compiled (uv's --compile-bytecode compiled every installed module: 23 CPU s).
# The venv is made without pip and uv put in by this Python's pip (22.3 and later: --python),
# then uv adds pip: 3.8 s where venv's own pip install and then uv's took 9.1; else ensurepip
$(CORE): pyproject.toml constraints.txt plant/_dynamics_kernel.c plant/dynamics_core.h controller/fuzzy/_kernel.c \
          controller/native/fuzzy_eval.c controller/native/fuzzy_eval.h \
          harness/engine/_fmi_calls.c harness/engine/cloop.c harness/engine/broyden.h \
          harness/experiment/native/sources.c harness/experiment/native/sources.h \
          controller/native/trajectory.c controller/native/trajectory.h
	test -x $(BIN)/python || $(PYTHON) -m venv --without-pip $(VENV)
	( ( $(PYTHON) -m pip --python $(BIN)/python install -q -c constraints.txt uv || \
	    ( $(ENSURE_PIP) && $(BIN)/python -m pip install -q -c constraints.txt uv ) ) && \
	  $(BIN)/uv pip install -q --python $(BIN)/python -c constraints.txt -e . pip ) || \
	( $(ENSURE_PIP) && $(BIN)/python -m pip install -q -c constraints.txt pip && \
	  $(BIN)/python -m pip install -q -c constraints.txt -e '.[test,docs]' )
	touch $(CORE)

# the extras' packages alone, not the project again (the FMU build beside it packs the
# project's compiled kernels); where uv could not be had, pip installed them above
$(STAMP): $(CORE)
	! test -x $(BIN)/uv || $(BIN)/uv pip install -q --python $(BIN)/python -c constraints.txt \
	  -r pyproject.toml --extra test --extra docs
	touch $(STAMP)

$(FMUS) &: $(CORE) $(FMU_SOURCES)
	$(BIN)/python -m fmus.build

$(CROSSCHECK): $(FMUS)
	$(BIN)/python -m harness.conformance.crosscheck
	touch $(CROSSCHECK)

# the whole loop as an SSP 1.0 archive of the standalone FMUs (harness/studies/ssp.py)
$(SSP): $(FMUS) harness/studies/ssp.py harness/experiment/runner.py \
        harness/experiment/scenarios/paper.toml controller/modes.py
	$(BIN)/python -m harness.studies.ssp

# the shipped fuzzy systems built into the C controller (the file is committed too)
controller/native/builtin_systems.c: controller/native/gen_builtin.py controller/data/in_diagonal.fis \
                                     controller/data/in_full.fis
	$(PYTHON) controller/native/gen_builtin.py

clean:
	rm -rf fmus/build results site
