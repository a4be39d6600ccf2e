# blurnav — every target sets up .venv from the pinned requirements on first use.
PY      ?= python3
VENV    := .venv
BIN     := $(VENV)/bin
STAMP   := $(VENV)/.installed
CONFIG  ?= configs/blurnav.toml
# The paper's learner as written (last weights, no re-localization, RBF width 1), for the reproduction
PAPER_CONFIG ?= configs/paper.toml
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

.PHONY: venv test lint train compress reproduce reproduce-shipped transfer density bench sweep ablation runtime-c c-prop clean results hil firmware firmware-test robustness fuzz deep scaling frontier oracle iterates iterates-s7 iterates-s9 midpoint budget all-results

# The install builds the C core extension (setup.py), so it reruns when the C sources change.
$(STAMP): requirements.txt pyproject.toml setup.py runtime_py/cbuild.py $(wildcard runtime_c/src/*.c runtime_c/include/*.h)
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

# run again after an interruption, it continues from the run's checkpoint
train: $(STAMP)
	$(BIN)/blurnav train --config $(CONFIG) --episodes $(EPISODES) --seed $(SEED) --out $(POLICY_OUT) \
	  $(if $(wildcard $(POLICY_OUT).ckpt),--resume)

# h's weight in the clustered and lookup space: 3 keeps the cluster policy within 1 % of the
# full one (README, C; chosen on worlds 101..200 by make midpoint)
H_WEIGHT ?= 3
compress: $(STAMP)
	$(BIN)/blurnav compress --policy $(POLICY_OUT) --episodes 100 --seed $(SEED) --h-weight $(H_WEIGHT) \
	  --out $(CLUSTERS_OUT) --header $(NAV_POLICY_HEADER) --plot results/clusters.png

# The controller's CAN pack/unpack code, generated from the DBC (never edited by hand)
CODEC_DIR := runtime_c/generated
CODEC_ARGS := --database-name nav_can --use-float --use-round --node NAV
$(CODEC_DIR)/nav_can.c: protocol/blurnav.dbc $(STAMP)
	@mkdir -p $(CODEC_DIR)
	$(BIN)/cantools generate_c_source $(CODEC_ARGS) -o $(CODEC_DIR) $<

# Host build of the C runtime against $(NAV_POLICY_HEADER) -> build/libnav.a
runtime-c: build/libnav.a

build/libnav.a: $(C_OBJ) build/runtime_c/nav_can.o
	ar rcs $@ $^

# no header yet (a fresh clone): say what makes one rather than make's "No rule to make target"
$(NAV_POLICY_HEADER):
	@echo "$@: no policy header; run 'make compress' first, or build against the kept" \
	  "fixture: make runtime-c NAV_POLICY_HEADER=runtime_c/fixtures/nav_policy_data.h" >&2; exit 1

build/runtime_c/nav_can.o: $(CODEC_DIR)/nav_can.c
	@mkdir -p $(dir $@)
	$(CC) $(CFLAGS_STRICT) -c $< -o $@

build/runtime_c/%.o: runtime_c/src/%.c $(wildcard runtime_c/include/*.h) $(NAV_POLICY_HEADER) $(CODEC_DIR)/nav_can.c
	@mkdir -p $(dir $@)
	$(CC) $(CFLAGS_STRICT) -Iruntime_c/include -I$(CODEC_DIR) -DNAV_POLICY_DATA='"$(abspath $(NAV_POLICY_HEADER))"' -c $< -o $@

# Every main-job output the README quotes, regenerated in order (about 15 min on 2 cores);
# `make reproduce` and `make ablation` are separate (longer).
results: $(STAMP)
	$(MAKE) sweep train
	$(BIN)/blurnav eval --policy learned:$(POLICY_OUT) --episodes 100 --seed $(SEED) --workers 2 \
	  --json --plot results/learned_episode.png > results/eval_learned.json
	$(MAKE) compress
	$(BIN)/blurnav eval --policy clusters:$(CLUSTERS_OUT) --episodes 100 --seed $(SEED) --workers 2 \
	  --json > results/eval_clusters.json
	$(BIN)/python -m trainer.consistency > results/consistency.txt
	$(BIN)/python -m trainer.parity > results/parity.txt
	$(MAKE) -s bench > results/bench.txt

# Every result the README quotes, in dependency order: what a change of the simulator, the filter
# or the learner must rerun (hours on 2 cores: the K = 50 reproduction alone took 2 h 22 min).
all-results: $(STAMP)
	$(MAKE) results
	$(MAKE) hil robustness frontier oracle midpoint budget ablation iterates deep firmware-test scaling
	$(MAKE) reproduce reproduce-shipped transfer density

# The cluster policy as a CAN node in the loop (issue E), 100 episodes -> results/hil_clusters.json,
# against `make results`' eval of it; then both on a second set of worlds (seeds 101..200)
hil: $(STAMP)
	$(BIN)/blurnav hil --policy clusters:$(CLUSTERS_OUT) --episodes 100 --seed $(SEED) --workers 2 \
	  --json > results/hil_clusters.json
	$(BIN)/blurnav compare results/hil_clusters.json results/eval_clusters.json
	$(BIN)/blurnav hil --policy clusters:$(CLUSTERS_OUT) --episodes 100 --seed 101 --workers 2 \
	  --json > results/hil_clusters_101.json
	$(BIN)/blurnav eval --policy clusters:$(CLUSTERS_OUT) --episodes 100 --seed 101 --workers 2 \
	  --json > results/eval_clusters_101.json
	$(BIN)/blurnav compare results/hil_clusters_101.json results/eval_clusters_101.json

sweep: $(STAMP)
	$(BIN)/blurnav sweep --config $(CONFIG) --scenario hallway --episodes 100 --seed $(SEED) --workers 2 --out results/sweep_hallway

reproduce: $(STAMP)
	$(BIN)/blurnav reproduce --config $(PAPER_CONFIG) --policies 50 --workers 2 --runtime c --out results/reproduce

# The same reproduction with the shipped config (configs/blurnav.toml) at K = 50 as in the paper; its
# policies and evaluations are rebuilt by the command, not kept in the repository
K_SHIPPED ?= 50
reproduce-shipped: $(STAMP)
	$(BIN)/blurnav reproduce --policies $(K_SHIPPED) --workers 2 --runtime c --out results/reproduce_shipped

# Issue B, Tables 1-2: what its 50 hallway policies of `make reproduce-shipped` do where they
# lose, beside the matching policies -> results/reproduce_shipped/transfer.md (run that first)
transfer: $(STAMP)
	$(BIN)/python -m trainer.transfer --policies $(K_SHIPPED) --workers 2

# Issue B: at each of Table 1's landmark densities, the baselines swept beside the policies of
# make reproduce-shipped (run that first) -> results/density/density.md
density: $(STAMP)
	$(BIN)/python -m trainer.density --policies $(K_SHIPPED) --workers 2

ablation: $(STAMP)
	$(BIN)/python -m trainer.ablation --config $(PAPER_CONFIG) --seeds 3 --workers 2

# Issue B: hand-made policies over (d, phi, h) around the best dual-mode one -> results/frontier/
frontier: $(STAMP)
	$(BIN)/python -m trainer.frontier --workers 2

# The shipped learner at 500, 1000 and 2000 learning episodes, 8 seeds, hallway and 2 m path:
# does it improve past the paper's 500? -> results/budget/ (about 8 min on 2 cores; after sweep)
budget: $(STAMP)
	$(BIN)/python -m trainer.budget --seeds 8 --budgets 500 1000 2000 --workers 2

# Issue B: the blur-free floor, rules that read the true pose error, and rules deciding every tick
# (make sweep first: it reads the best dual-mode) -> results/oracle/
oracle: $(STAMP)
	$(BIN)/python -m trainer.oracle --workers 2

# Issue B: which weights of a Sarsa run to ship (the last, or the mean over the last episodes),
# at RBF width 1 and 0.5, nominal and under 10 % mismatches (issue D's case) -> results/iterates/,
# on the paper's learner; then the same with the filter's re-localization on (D), the width-0.5
# runs on other worlds (101..160), and a finer entropy grid: the evidence for configs/blurnav.toml
iterates: $(STAMP)
	$(BIN)/python -m trainer.iterates --config $(PAPER_CONFIG) --workers 2
	$(BIN)/python -m trainer.iterates --config $(PAPER_CONFIG) --widths 0.5 1.0 \
	  --set filter.recover_frames=10 --out results/iterates/recover --workers 2
	$(BIN)/python -m trainer.iterates --config $(PAPER_CONFIG) --widths 0.5 \
	  --set filter.recover_frames=10 --eval-seed 101 --out results/iterates/recover_heldout --workers 2
	$(BIN)/python -m trainer.iterates --config $(PAPER_CONFIG) --widths 0.5 \
	  --set filter.recover_frames=10 --set learning.rbf_counts=[10,3,6] \
	  --out results/iterates/explore_grid --workers 2
	$(MAKE) iterates-s7 iterates-s9

# Session 7's probes on the shipped config: the trace kind x the entropy range of the RBF grid
# (width 0.5, the mean of the last 300), each on worlds 1..60, the adopted pair also on 101..160
S7 := $(BIN)/python -m trainer.iterates --widths 0.5 --windows 300 --workers 2
REPLACING := --set 'learning.traces="replacing"'
H16 := --set 'learning.h_range=[-16.0,-2.0]'
# session 7's shipped range (the default until session 9)
H12 := --set 'learning.h_range=[-12.0,-3.0]'
iterates-s7: $(STAMP)
	$(S7) $(REPLACING) $(H16) --out results/iterates/s7_replacing_h16
	$(S7) $(H16) --out results/iterates/s7_trueonline_h16
	$(S7) $(REPLACING) $(H12) --out results/iterates/s7_replacing_h12
	$(S7) $(H12) --out results/iterates/s7_trueonline_h12
	$(S7) $(REPLACING) $(H12) --eval-seed 101 --out results/iterates/s7_replacing_h12_heldout
	$(S7) $(H12) --eval-seed 101 --out results/iterates/s7_trueonline_h12_heldout
	$(S7) $(REPLACING) $(H16) --set 'learning.rbf_counts=[5,3,4]' --out results/iterates/s7_replacing_h16_d5

# Session 9's probes: where the grid's h centres fall (the shipped [-13.5, -4.5] puts a midpoint
# on the best dual-mode threshold, -6), on worlds 1..60 and 101..160; and session 7's learner at a
# 1.0 s decision period
iterates-s9: $(STAMP)
	$(S7) --set 'learning.h_range=[-13.5,-4.5]' --out results/iterates/s9_h135
	$(S7) --set 'learning.h_range=[-13.5,-4.5]' --eval-seed 101 --out results/iterates/s9_h135_heldout
	$(S7) --set 'learning.h_range=[-14.0,-5.0]' --out results/iterates/s9_h14_5
	$(S7) --set 'learning.h_range=[-13.0,-4.0]' --out results/iterates/s9_h13_4
	$(S7) --set 'learning.h_range=[-13.0,-5.0]' --set 'learning.rbf_counts=[10,3,5]' \
	  --out results/iterates/s9_h13_5c5
	$(S7) $(H12) --set policy.decision_period=1.0 --out results/iterates/s9_decision1

# Session 9: the main job with the entropy range that puts a grid midpoint on the best dual-mode
# threshold (-6, the shipped range since session 9, named here), and its cluster policy at h weight
# 1 (loses 5.8 %) and 3 (the shipped weight), on worlds 1..100 and 101..200 -> results/midpoint/
MIDPOINT := --config $(CONFIG) --set 'learning.h_range=[-13.5,-4.5]'
MID := results/midpoint
midpoint: $(STAMP)
	@mkdir -p $(MID)
	$(BIN)/blurnav train $(MIDPOINT) --episodes $(EPISODES) --seed $(SEED) --out $(MID)/policy_hallway.json
	for s in 1 101; do $(BIN)/blurnav eval $(MIDPOINT) --policy learned:$(MID)/policy_hallway.json \
	  --episodes 100 --seed $$s --workers 2 --json > $(MID)/eval_learned_$$s.json || exit 1; done
	for w in 1 3; do \
	  $(BIN)/blurnav compress $(MIDPOINT) --policy $(MID)/policy_hallway.json --episodes 100 --seed $(SEED) \
	    --h-weight $$w --out $(MID)/clusters_h$$w.json || exit 1; \
	  for s in 1 101; do $(BIN)/blurnav eval $(MIDPOINT) --policy clusters:$(MID)/clusters_h$$w.json \
	    --episodes 100 --seed $$s --workers 2 --json > $(MID)/eval_clusters_h$${w}_$$s.json || exit 1; done; \
	done

bench: $(STAMP)
	$(BIN)/python -m trainer.bench --config $(CONFIG)

# Issue D: the main policy under 10 % landmark mismatches, with the default gate and without it
robustness: $(STAMP)
	$(BIN)/blurnav eval --policy learned:$(POLICY_OUT) --episodes 100 --seed $(SEED) --workers 2 \
	  --set world.mismatch_rate=0.1 --json > results/robustness_gate.json
	$(BIN)/blurnav eval --policy learned:$(POLICY_OUT) --episodes 100 --seed $(SEED) --workers 2 \
	  --set world.mismatch_rate=0.1 --set filter.gate_chi2=0 --json > results/robustness_nogate.json
	$(BIN)/blurnav compare results/robustness_gate.json results/robustness_nogate.json

# Issue E: the C frame decoders fuzzed under ASan + UBSan, 10^7 inputs
fuzz: $(STAMP) $(CODEC_DIR)/nav_can.c
	@mkdir -p build
	$(CC) -std=c99 -O1 -g -fsanitize=address,undefined -fno-sanitize-recover=all -Iruntime_c/include \
	  -I$(CODEC_DIR) -DNAV_POLICY_DATA='"$(abspath runtime_c/fixtures/nav_policy_data.h)"' \
	  runtime_c/tests/fuzz_node.c runtime_c/src/*.c $(CODEC_DIR)/nav_can.c -lm -o build/fuzz_node
	build/fuzz_node 10000000 7

# Issue G: DQN against Sarsa(lambda) on the same environment (CPU torch, pinned in
# requirements-deep.txt; not part of make test)
deep: $(STAMP)
	$(BIN)/python -m pip install -q -r requirements-deep.txt
	$(BIN)/python -m trainer.deep --sarsa $(POLICY_OUT) --out results/deep

# Issue G: the same small reproduction on 1 and 2 joblib workers and on a 2-worker dask
# LocalCluster: wall times and the hash of each table (equal) -> results/scaling.txt
SCALE_ARGS := --policies 2 --episodes 50 --eval-episodes 10 --runtime c
scaling: $(STAMP)
	rm -rf build/scaling && : > results/scaling.txt
	for mode in "--workers 1" "--workers 2" "--backend dask --workers 2"; do \
	  d=build/scaling/$$(echo $$mode | tr -d ' -'); \
	  $(BIN)/blurnav reproduce $(SCALE_ARGS) --out $$d $$mode 2>&1 >/dev/null \
	    | tr "\r" "\n" | grep -a "wall time" | sed "s|^|$$mode: |" >> results/scaling.txt; \
	  sha256sum $$d/reproduce.json >> results/scaling.txt; \
	done
	cat results/scaling.txt

# Cortex-M4F firmware (issue F): cross-build and memory budget; its tests on QEMU's MPS2-AN386
firmware: $(STAMP)
	$(BIN)/python -m trainer.firmware build

firmware-test: $(STAMP)
	$(BIN)/python -m trainer.firmware test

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
