# One entry point for set-up, tests and the demo. Every target creates .venv when missing.
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.cuvo-installed

.PHONY: setup test test-slow demo demo-quick bench clean

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	# torch in the same command as the project, so pip takes the local CPU wheel instead of a CUDA build
	$(PY) -m pip install -q "torch==2.13.0" -e ".[dev]"
	touch $(STAMP)

setup: $(STAMP)

test: $(STAMP)
	$(PY) -m pytest -q -n 2 -p no:cacheprovider

# Slow tests only; pytest's exit code 5 ("no tests collected") is not a failure.
test-slow: $(STAMP)
	$(PY) -m pytest -q -p no:cacheprovider -m slow; rc=$$?; [ $$rc -eq 0 ] || [ $$rc -eq 5 ]

demo: $(STAMP)
	$(VENV)/bin/cuvo demo --overwrite

# The reduced demo CI runs (6 small frames, 2 flow iterations), into a temporary folder.
demo-quick: $(STAMP)
	out=$$(mktemp -d) && $(VENV)/bin/cuvo demo --quick --no-progress --out $$out/demo && rm -rf $$out

bench: $(STAMP)
	for f in benchmarks/bench_*.py; do $(PY) $$f || exit 1; done

clean:
	rm -rf $(VENV) build *.egg-info src/*.egg-info
