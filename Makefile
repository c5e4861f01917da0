# trex: two commands on a fresh machine
#   make book   set up, run every notebook with papermill (PROFILE=full|quick), build the Jupyter Book
#   make test   set up, then ruff + pytest (unit, pipeline, smoke book: papermill + jupyter-book + chromium) + nbval
#   make test-fast   the tests not marked slow, for the edit-test loop
PY      ?= python3
VENV    ?= .venv
BIN     := $(VENV)/bin
PROFILE ?= full
# test processes (pytest-xdist, one test file each at a time, so that a file's shared fixtures are built once):
# the CPU count, at most 4
TEST_WORKERS ?= $(shell n=$$(nproc 2>/dev/null || echo 2); echo $$(( n < 4 ? n : 4 )))
export MUJOCO_GL ?= egl
# the book's machinery (trexbook/) is imported from the checkout, not installed
export PYTHONPATH := $(CURDIR)$(if $(PYTHONPATH),:$(PYTHONPATH))

.PHONY: setup pla book test test-fast lint clean-book

$(VENV)/.installed: pyproject.toml
	$(PY) -m venv $(VENV)
	$(BIN)/pip install -q torch==2.13.0
	$(BIN)/pip install -q -e '.[book,test,experts]'
	@command -v chromium >/dev/null || (apt-get update -qq && apt-get install -y -qq chromium >/dev/null) \
	  || echo "could not install chromium: the book check in the tests will fail"
	touch $@

setup: $(VENV)/.installed

pla: setup                      ## the default cell: the shipped HalfCheetah expert at (0.5, 0.5), paper parameters
	$(BIN)/trex pla --env halfcheetah --preference 0.5 0.5

book: setup                     ## papermill batch (resumable) then jupyter-book; PROFILE=quick builds runs/book-quick
	$(BIN)/python -m trexbook --profile $(PROFILE)
	$(BIN)/jupyter-book build $(if $(filter full,$(PROFILE)),.,runs/book-$(PROFILE)) -W -n --keep-going

lint: setup
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

test: lint                      ## what CI runs (.ci/run); the tests' runs and records go to a scratch folder
	$(BIN)/python -m trexbook.generated --check  # in seconds: a page or README block out of date (tests/test_generated.py)
	scratch=$$(mktemp -d -t trex-tests-XXXXXX); \
	TREX_SCRATCH=$$scratch $(BIN)/pytest -q -n $(TEST_WORKERS) --dist loadfile --durations=15 tests \
	  && TREX_SCRATCH=$$scratch TREX_PROFILE=smoke $(BIN)/pytest -q -n $(TEST_WORKERS) --dist loadfile --nbval-lax notebooks; \
	rc=$$?; rm -rf $$scratch; exit $$rc

test-fast: setup                ## the edit-test loop: the tests not marked slow (pytest -m "not slow")
	$(BIN)/pytest -q -n $(TEST_WORKERS) --dist loadfile -m "not slow" tests

clean-book:
	rm -rf _build
