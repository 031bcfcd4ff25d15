# Plain verbs. `make test` and `make run` each do the whole set-up on a fresh machine first.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
OUT    ?= results/default

.PHONY: setup run test test-slow lint bench bench-deps system-deps clean

setup: $(STAMP)

# torch==2.13.0 first: it is the CPU build this machine has on disk; an unpinned torch would pull a
# multi-GB CUDA build. pyfuzzylite declares numpy<2 but works with numpy 2, hence --no-deps.
$(STAMP): pyproject.toml Makefile
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet torch==2.13.0
	$(BIN)/pip install --quiet -e '.[all,test]'
	$(BIN)/pip install --quiet --no-deps pyfuzzylite==8.0.6
	touch $@

# fuzzylite 6.0 (Debian) reads our .fcl export in the tests; best effort: the test skips, saying
# why, where it cannot be installed (no root, no apt).
system-deps:
	@command -v fuzzylite >/dev/null 2>&1 || { \
	  if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then \
	    (apt-get update -qq && apt-get install -y -qq fuzzylite) >/dev/null 2>&1 \
	      || echo "note: could not apt-get install fuzzylite; the FCL test will skip"; \
	  else echo "note: fuzzylite (Debian) absent and not installable here; the FCL test will skip"; fi; }

# The main job: the gradient trainer on the default learning scenario (about 20 s); prints the
# before/after table and where everything was written.
run: $(STAMP)
	$(BIN)/torchprox learn --trainer gradient --out $(OUT) --overwrite

# both cores (pytest-xdist, one worker per CPU; a file's tests stay on one worker, so its module
# fixtures are built once) and one OpenMP thread per worker: two workers' thread pools spinning
# against each other on two cores cost more than they give (docs/development.md)
test: $(STAMP) system-deps
	OMP_NUM_THREADS=1 $(BIN)/python -m pytest -q -m "not slow" -n auto --dist loadfile

# the slow tests include the Ray ones: install the optional ray extra first
$(VENV)/.ray: $(STAMP)
	$(BIN)/pip install --quiet -e '.[all,test,ray]'
	touch $@

test-slow: $(VENV)/.ray system-deps
	$(BIN)/python -m pytest -q -m slow

# the linters are pinned in the optional lint extra (ruff's default rule set moves between releases)
$(VENV)/.lint: $(STAMP)
	$(BIN)/pip install --quiet -e '.[all,test,lint]'
	touch $@

# ruff (settings in pyproject's [tool.ruff]) over all the Python, then mypy ([tool.mypy]) over the
# two packages; both run, so one report shows everything, and lint fails if either found anything
lint: $(VENV)/.lint
	@rc=0; \
	echo "$(BIN)/ruff check torchprox trainers experiments tests"; \
	$(BIN)/ruff check torchprox trainers experiments tests || rc=1; \
	echo "$(BIN)/mypy torchprox trainers"; \
	$(BIN)/mypy torchprox trainers || rc=1; \
	exit $$rc

# OMPL (Debian's libompl-dev) for the planning benchmark's C++ T-RRT peer; best effort: the
# benchmark prints why it skips OMPL where it cannot be installed.
bench-deps:
	@[ -f /usr/include/ompl-1.5/ompl/geometric/planners/rrt/TRRT.h ] || { \
	  if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then \
	    (apt-get update -qq && apt-get install -y -qq --no-install-recommends libompl-dev) >/dev/null 2>&1 \
	      || echo "note: could not apt-get install libompl-dev; the planning benchmark skips OMPL"; \
	  else echo "note: libompl-dev absent and not installable here; the planning benchmark skips OMPL"; fi; }

# torch-fis 0.2 (the other differentiable Mamdani library on PyPI) is bench_fis.py's peer; --no-deps
# keeps pip from replacing the CPU torch
bench: $(STAMP) bench-deps
	$(BIN)/pip install --quiet --no-deps torch-fis==0.2.0
	$(BIN)/python experiments/bench_fis.py
	$(BIN)/python experiments/bench_costmap.py
	$(BIN)/python experiments/bench_costmap.py --shared
	$(BIN)/python experiments/bench_planning.py
	$(BIN)/python experiments/bench_reward.py
	$(BIN)/python experiments/bench_steps.py --cache-dir tests/data
	$(BIN)/python experiments/bench_crowd.py --trrt
	$(BIN)/python experiments/bench_ros_node.py

clean:
	rm -rf $(VENV) results runs .pytest_cache .mypy_cache .ruff_cache
