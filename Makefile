# Quick start: `make demo` runs the main job, `make test` passes the tests.
# Both create the virtual environment .venv on first use and reuse it after.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test benchmarks clean

$(STAMP): setup.py setup.cfg
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet -e '.[train,test,ros]'
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/gpg-demo --out runs/demo

test: $(STAMP)
	$(BIN)/python -m pytest -q -n 2 tests

benchmarks: $(STAMP)
	$(BIN)/python benchmarks/training_throughput.py
	$(BIN)/python benchmarks/eval_step_time.py

clean:
	rm -rf runs build *.egg-info
