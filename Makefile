# blurnav — every target sets up .venv from the pinned requirements on first use.
PY      ?= python3
VENV    := .venv
BIN     := $(VENV)/bin
STAMP   := $(VENV)/.installed
CONFIG  ?= configs/blurnav.toml
SEED    ?= 1
EPISODES ?= 500
POLICY_OUT ?= results/policy_hallway.json

.PHONY: venv test lint train compress reproduce bench sweep clean

$(STAMP): requirements.txt pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q -r requirements.txt
	$(BIN)/python -m pip install -q --no-deps --no-build-isolation -e .
	touch $(STAMP)

venv: $(STAMP)

lint: $(STAMP)
	$(BIN)/ruff check sim runtime_py trainer tests
	$(BIN)/ruff format --check sim runtime_py trainer tests

test: lint
	$(BIN)/python -m pytest

train: $(STAMP)
	$(BIN)/blurnav train --config $(CONFIG) --episodes $(EPISODES) --seed $(SEED) --out $(POLICY_OUT)

compress: $(STAMP)
	@echo "compress: policy compression is issue C and is not implemented yet" >&2; exit 2

sweep: $(STAMP)
	$(BIN)/blurnav sweep --config $(CONFIG) --scenario hallway --episodes 100 --seed $(SEED) --out results/sweep_hallway

reproduce: sweep

bench: $(STAMP)
	$(BIN)/python -m trainer.bench --config $(CONFIG)

clean:
	rm -rf $(VENV) build *.egg-info
