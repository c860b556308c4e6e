# Two entry points for a new user (see README):
#   make demo   set up .venv and run the main job
#   make test   set up .venv and run the whole test suite
# and `make docs` serves the documentation site (MkDocs) on http://127.0.0.1:8000
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: setup demo test docs lint bench long stress soak pilot-tank learn clean

EXTRAS := ros,plot,camera,dev,learn
# The install goes through uv (a pip-compatible installer in Rust: the same packages, 11 s
# against pip's 70 s on a fresh clone here), given pip's own constraints and find-links so
# that both pick the same versions; where uv cannot be had or fails, pip does it. Byte-code
# is compiled at install, as pip does: uv leaves it out by default, and where
# PYTHONDONTWRITEBYTECODE is set (as on this machine) every process then compiled every
# module it imported, each time (a node's imports took 1.3 s instead of 0.65); the
# project's own modules too (an editable install: compileall).
# (recursive `=`: read only when the set-up runs)
PIPCFG = $(firstword $(shell $(PYTHON) -m pip config list 2>/dev/null | \
	sed -n "s/^.*[.]$(1)='\(.*\)'$$/\1/p"))
UV_FLAGS = $(if $(call PIPCFG,constraint),--constraint $(call PIPCFG,constraint)) \
	$(if $(call PIPCFG,find-links),--find-links $(call PIPCFG,find-links))

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	( $(BIN)/python -m pip install --quiet uv && \
	  $(BIN)/uv pip install --python $(BIN)/python --quiet --compile-bytecode $(UV_FLAGS) \
	    -e '.[$(EXTRAS)]' ) || \
	( $(BIN)/python -m pip install --quiet --upgrade pip && \
	  $(BIN)/python -m pip install --quiet -e '.[$(EXTRAS)]' )
	$(BIN)/python -m compileall -q src > /dev/null
	touch $(STAMP)

setup: $(STAMP)

demo: $(STAMP)
	$(BIN)/fish demo --output demo_output

# The simulator's numba kernels compiled into the cache first (both at once: 30 s on a fresh
# clone, a warm cache seconds), then the in-process tests on every core (pytest-xdist, a
# file to a worker, the slowest files first: SLOW_FIRST in tests/conftest.py), then the
# tests over DDS on three workers: the modules that start `fish up` or the camera loop one
# after another on one worker, the others (a node or two each) beside them on the other
# two, each module whole (HEAVY in tests/system/conftest.py). Two of the heavy ones at once
# starve each other on two cores (tried: `-n 2 --dist loadfile` failed once in each of
# three fresh-clone runs); the light ones leave enough of the cores idle (waiting for
# nodes, for sim time) that a third worker fills them: 4:13 against 4:52 for two. The
# documentation site is built first with --strict, so that a broken link or a missing page
# fails.
test: $(STAMP)
	$(BIN)/ruff check src tests benchmarks ros docs/hooks
	$(BIN)/ruff format --check src tests benchmarks ros docs/hooks
	$(BIN)/lint-imports
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict --quiet
	$(BIN)/python -m fish_dynamics_sim.dynamics_numba
	$(BIN)/python -m pytest -q -n auto --dist loadfile --no-loadscope-reorder --durations=15 \
		--ignore=tests/system
	$(BIN)/python -m pytest -q -n 3 --dist loadgroup --durations=15 tests/system

docs: $(STAMP)
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs serve

lint: $(STAMP)
	$(BIN)/ruff check src tests benchmarks ros docs/hooks
	$(BIN)/ruff format --check src tests benchmarks ros docs/hooks
	$(BIN)/lint-imports

bench: $(STAMP)
	$(BIN)/python benchmarks/bench_cpg.py

# Not part of CI: the minutes-long scenarios over DDS (the live rectangle lap); their short
# offline counterparts run in `make test`.
long: $(STAMP)
	HYPOTHESIS_PROFILE=long $(BIN)/python -m pytest -q -m 'long or fuzz' --durations=10

# Not part of CI: the system tests RUNS times unloaded and RUNS times with every core busy,
# a table of test x run and every failure's message (see benchmarks/stress.py).
RUNS ?= 5
stress: $(STAMP)
	$(BIN)/python benchmarks/stress.py --runs $(RUNS)

# Not part of CI: fish up --record for MINUTES with gait changes and a loaded middle third,
# then the bag checked (see benchmarks/soak.py).
MINUTES ?= 10
soak: $(STAMP)
	$(BIN)/python benchmarks/soak.py --minutes $(MINUTES)

# Not part of CI: MINUTES of random gotos over DDS (fish up with the camera and the tracker,
# the pilot on head_pose), the wall contacts and arrivals printed (see benchmarks/pilot_tank.py).
pilot-tank: $(STAMP)
	$(BIN)/python benchmarks/pilot_tank.py --minutes $(MINUTES)

# Not part of CI: train the learned pilot's goto policy for real (PPO, torch on one thread,
# at the lowest priority: the machine is shared), then the side-by-side benchmark against
# integral LOS (see docs/guides/learned-pilot.md). STEPS environment steps.
STEPS ?= 360000
learn: $(STAMP)
	nice -n 19 $(BIN)/fish learn goto --steps $(STEPS) --envs 32 -o learn_output/goto
	nice -n 19 $(BIN)/python benchmarks/bench_learned_pilot.py \
		--policy learn_output/goto/policy.npz -o learn_output/bench

clean:
	rm -rf $(VENV) demo_output .pytest_cache site
