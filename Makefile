# azimuthsim: `make demo` and `make test` create .venv when it is missing, from the lock.
# docs/development.md says when to run each target (lock, test-latest, dist, smoke).
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
LOCK := requirements/dev.lock
LATEST := .venv-latest

.PHONY: demo test test-latest lint lock lock-upgrade dist smoke bench clean

# The exact versions the tests ran with (requirements/dev.lock, hashed, wheels only), then the
# project itself with no dependency resolution of its own: a fresh clone installs what was tested,
# any day. The lock is for Python 3.11; a venv made from another lock is made afresh (pip would
# leave behind what a new lock dropped); a version bump in __init__.py reinstalls the metadata.
$(STAMP): pyproject.toml $(LOCK) src/azimuthsim/__init__.py
	$(call venv_from_lock)
	$(BIN)/python -m pip install --quiet --no-deps --no-build-isolation -e .
	$(BIN)/python -m pip check
	touch $(STAMP)

define venv_from_lock
	@$(PYTHON) -c 'import sys; sys.exit(sys.version_info[:2] != (3, 11))' || { echo "make: the \
	lock is for Python 3.11 and $(PYTHON) is another: make PYTHON=python3.11" >&2; exit 1; }
	if [ -d $(VENV) ] && ! cmp -s $(LOCK) $(VENV)/installed.lock; then rm -rf $(VENV); fi
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --require-hashes --no-deps --only-binary=:all: -r $(LOCK)
	cp $(LOCK) $(VENV)/installed.lock
endef

# The checks of `make test` and `make test-latest`, run with the tools of the venv $(1).
define checks
	$(1)/ruff check src tests benchmarks scripts examples
	$(1)/mypy
	$(1)/lint-imports --no-cache
	$(1)/python -m pytest
endef

demo: $(STAMP)
	$(BIN)/azimuthsim paper --out out/

test: $(STAMP)
	$(call checks,$(BIN))

# The newest versions pyproject.toml's ranges allow, in a venv of their own made afresh: keeps the
# ranges honest (docs/development.md). Not run by .ci/run.
test-latest:
	rm -rf $(LATEST)
	$(PYTHON) -m venv $(LATEST)
	$(LATEST)/bin/python -m pip install --quiet --upgrade pip
	$(LATEST)/bin/python -m pip install --quiet --upgrade --upgrade-strategy eager -e ".[all,dev]"
	$(LATEST)/bin/python -m pip freeze --exclude-editable > $(LATEST)/freeze.txt
	$(call checks,$(LATEST)/bin)

# Write the lock from pyproject.toml's ranges, for Python 3.11 on linux x86-64, with every file's
# hash; and requirements/wheel.lock, the same versions for the wheel's smoke test (core, fmu,
# console). `make lock` keeps every pin that still fits its range and adds what is new (after a
# range changed or a dependency came in); `make lock-upgrade` moves every pin to the newest
# allowed version (after `make test-latest` passed). Then `make test` before committing both.
# Needs only the lock's tools (uv), not the project: a new dependency cannot stop it.
UV_COMPILE = $(BIN)/uv pip compile --generate-hashes --python-version 3.11 \
  --python-platform x86_64-manylinux_2_28 --custom-compile-command "make lock" --quiet

lock lock-upgrade: $(VENV)/installed.lock
	$(UV_COMPILE) pyproject.toml requirements/tools.in --all-extras \
	  $(if $(filter lock-upgrade,$@),--upgrade) -o $(LOCK)
	$(UV_COMPILE) pyproject.toml --extra fmu --extra console -c $(LOCK) -o requirements/wheel.lock

$(VENV)/installed.lock:
	$(call venv_from_lock)

lint: $(STAMP)
	$(BIN)/ruff check src tests benchmarks scripts examples
	$(BIN)/mypy
	$(BIN)/lint-imports --no-cache

# The release: sdist and wheel in dist/, both through `twine check`.
dist: $(STAMP)
	rm -rf dist build src/*.egg-info  # a stale SOURCES.txt would carry files into the sdist
	$(BIN)/python -m build --no-isolation --outdir dist .
	$(BIN)/twine check --strict dist/*

# The wheel installed as a user would (not editable, no dev extra) into a fresh venv outside the
# clone, and every command tried from a folder outside it (scripts/smoke_wheel.sh).
smoke: dist
	PYTHON=$(PYTHON) bash scripts/smoke_wheel.sh dist

bench: $(STAMP)
	$(BIN)/python benchmarks/run.py
	$(BIN)/python benchmarks/console.py
	$(BIN)/python benchmarks/soak_dp.py
	$(BIN)/python benchmarks/level1.py
	$(BIN)/python benchmarks/capability.py
	$(BIN)/python benchmarks/allocation.py

clean:
	rm -rf $(VENV) $(LATEST) out build dist *.egg-info src/*.egg-info
