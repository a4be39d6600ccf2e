# blurnav — every target sets up .venv from the pinned requirements on first use.
PY      ?= python3
VENV    := .venv
BIN     := $(VENV)/bin
STAMP   := $(VENV)/.installed
CONFIG  ?= configs/blurnav.toml
SEED    ?= 1
EPISODES ?= 500
POLICY_OUT ?= results/policy_hallway.json
CLUSTERS_OUT ?= results/policy_hallway.clusters.json
# The generated policy header the C runtime is built with; `make compress` writes it here.
NAV_POLICY_HEADER ?= runtime_c/generated/nav_policy_data.h
CC      ?= gcc
CFLAGS_STRICT := -std=c99 -Wall -Wextra -Wpedantic -Wconversion -Wdouble-promotion -Werror -O2
C_SRC   := $(wildcard runtime_c/src/*.c)
C_OBJ   := $(patsubst runtime_c/src/%.c,build/runtime_c/%.o,$(C_SRC))

.PHONY: venv test lint train compress reproduce bench sweep ablation runtime-c c-prop clean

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
	$(BIN)/blurnav compress --policy $(POLICY_OUT) --episodes 100 --seed $(SEED) \
	  --out $(CLUSTERS_OUT) --header $(NAV_POLICY_HEADER) --plot results/clusters.png

# Host build of the C runtime against $(NAV_POLICY_HEADER) -> build/libnav.a
runtime-c: build/libnav.a

build/libnav.a: $(C_OBJ)
	ar rcs $@ $^

build/runtime_c/%.o: runtime_c/src/%.c $(wildcard runtime_c/include/*.h) $(NAV_POLICY_HEADER)
	@mkdir -p $(dir $@)
	$(CC) $(CFLAGS_STRICT) -Iruntime_c/include -DNAV_POLICY_DATA='"$(abspath $(NAV_POLICY_HEADER))"' -c $< -o $@

sweep: $(STAMP)
	$(BIN)/blurnav sweep --config $(CONFIG) --scenario hallway --episodes 100 --seed $(SEED) --out results/sweep_hallway

reproduce: $(STAMP)
	$(BIN)/blurnav reproduce --policies 50 --workers 2 --out results/reproduce

ablation: $(STAMP)
	$(BIN)/python -m trainer.ablation --seeds 3 --workers 2

bench: $(STAMP)
	$(BIN)/python -m trainer.bench --config $(CONFIG)

# The C filter's property test, 10^6 random steps with hostile inputs, float and double builds
c-prop:
	@mkdir -p build
	for def in "" -DNAV_REAL_DOUBLE; do \
	  $(CC) -std=c99 -O2 $$def -Iruntime_c/include runtime_c/tests/prop_ukf.c \
	    runtime_c/src/nav_ukf.c runtime_c/src/nav_status.c -lm -o build/prop_ukf && \
	  echo "$${def:-float}: $$(build/prop_ukf 1000000 1)" || exit 1; \
	done

clean:
	rm -rf $(VENV) build *.egg-info
