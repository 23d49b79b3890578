# bipedsim: two commands on a fresh machine, `make run` and `make test`.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed-stamp

.PHONY: setup codegen build run test test-all fuzz bench dist mutate clean

setup: $(STAMP)

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --disable-pip-version-check -e '.[test]'
	touch $(STAMP)

# Regenerate generated/ from the model specs (byte-identical for unchanged specs); MODEL=NAME regenerates one.
codegen: $(STAMP)
	PYTHONHASHSEED=0 $(PY) -m codegen $(MODEL)

# Compile the generated C into shared libraries, cached under build/.
build: $(STAMP)
	$(PY) -m bipedsim build

# Walk case 3 of Olensek & Matjacic's Table 2 for 60 steps; figures and data in out/case3.
run: build
	$(PY) -m bipedsim run case3 --out out/case3

test: build
	$(PY) -m pytest -q

# The long runs too (marked slow).
test-all: build
	$(PY) -m pytest -q -m ''

# Property-based fuzzing (issue #15): thousands of hypothesis draws of tests/test_fuzz.py in FUZZ_JOBS
# processes, niced; FUZZ_SCALE multiplies the draws of each test (1: 1500 walks, 2000 API and 6000 engine draws, about 20 minutes on 2 cores).
# Failures are kept in tests/hypothesis-db (commit it) and replayed first by the next run.
FUZZ_JOBS  ?= 2
FUZZ_SCALE ?= 1
fuzz: build
	BIPEDSIM_FUZZ=1 BIPEDSIM_FUZZ_SCALE=$(FUZZ_SCALE) nice -n 10 $(PY) -m pytest -q -p xdist -n $(FUZZ_JOBS) \
		--hypothesis-show-statistics tests/test_fuzz.py

bench: build
	$(PY) -m bipedsim bench

# The wheel and sdist of a release (dist/): what `pip install` gives a user, a CI job or a dask worker.
dist: $(STAMP)
	$(PY) -m build --outdir dist

# Mutation testing of the runtime's core (docs/mutation.md; not part of `make test`): every
# module with its own tests, two modules at a time, in scratch copies under build/mutation.
# MUTATE_ARGS="--cap 100" samples at most 100 mutants a module; "--again" re-tests the survivors.
MUTATE_ARGS ?=
MUTATE_STAMP := $(VENV)/.mutate-stamp
$(MUTATE_STAMP): $(STAMP) pyproject.toml
	$(PY) -m pip install --quiet --disable-pip-version-check -e '.[test,mutate]'
	touch $(MUTATE_STAMP)

mutate: build $(MUTATE_STAMP)
	nice -n 10 $(PY) mutation/mutate.py $(MUTATE_ARGS)

clean:
	rm -rf build dist
