# Quick start: `make demo` and `make test` on a fresh machine.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test test-fast bench clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e '.[test]'
	touch $(STAMP)

demo: $(STAMP)
	MPLBACKEND=Agg $(BIN)/python scripts/demo.py

# one BLAS thread per process: the suite runs on 2 shared cores, where BLAS threads only oversubscribe
TESTENV := MPLBACKEND=Agg OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 MKL_NUM_THREADS=1

test: $(STAMP)
	$(TESTENV) $(BIN)/python -m pytest -q -ra

test-fast: $(STAMP)
	$(TESTENV) $(BIN)/python -m pytest -q -m "not slow"

bench: $(STAMP)
	for f in scripts/bench/*.py; do MPLBACKEND=Agg $(BIN)/python $$f || exit 1; done

clean:
	rm -rf out build *.egg-info .pytest_cache
