# blurnav: every target sets up .venv from the pinned requirements on first use.
# Each target's comment says what it makes; the research probes' targets are in research/research.mk.
PY       ?= python3
VENV     := .venv
BIN      := $(VENV)/bin
STAMP    := $(VENV)/.installed
CONFIG   ?= configs/building.toml
PAPER_CONFIG ?= configs/paper.toml
SEED     ?= 1
EPISODES ?= 500
FAMILIES ?= building grounds
RUNS     ?= 2
POLICY_OUT   ?= results/policy.json
CLUSTERS_OUT ?= results/policy.clusters.json
NAV_POLICY_HEADER ?= runtime_c/generated/nav_policy_data.h
CLUSTERS_PLOT ?= results/clusters.png
# ROBOT=FILE: a robot file (configs/robots/) for train, compress, building, firmware and flash
ROBOT    ?=
ROBOT_ARG = $(if $(ROBOT),--robot $(ROBOT))
# further options for blurnav compress, e.g. COMPRESS_ARGS="--tune-episodes 0"
COMPRESS_ARGS ?=
CC       ?= gcc

.PHONY: venv lint test guide-test research-test train compress building policy-hallway map sweep reproduce results hil hil-cia402 hil-memory socketcan compression bench \
  runtime-c c-check codec firmware firmware-test flash clean

# The install builds the C extensions (setup.py), so it reruns when their C sources or the DBC change.
$(STAMP): requirements.txt pyproject.toml setup.py runtime_py/cbuild.py sim/cbuild.py runtime_c/strict.flags \
  runtime_c/codec/nav_can.c runtime_c/codec/nav_can.h $(wildcard runtime_c/src/*.c runtime_c/include/*.h sim/csrc/*.c sim/csrc/*.h)
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q -r requirements.txt
	$(BIN)/python -m pip install -q --no-deps --no-build-isolation -e .
	touch $(STAMP)

venv: $(STAMP)  ## the virtual environment, from requirements.txt

lint: $(STAMP)  ## ruff check and format check, and the repository checks (README, results/, manifest, import layout)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/python -m pytest -p no:cacheprovider -m repo tests/test_readme.py tests/test_results.py tests/test_layout.py

test: lint  ## lint and the test suite (tests/), on two processes (pytest-xdist; a test file stays in one)
	$(BIN)/python -m pytest -n 2 --dist loadfile -m "not repo and not guide"

guide-test: $(STAMP)  ## docs/your-robot.md run command by command at test sizes (map, robot file, calibrate, train compress, check, flash)
	$(BIN)/python -m pytest -m guide tests/test_guide.py

research-test: $(STAMP)  ## the research probes' tests (research/tests/), on two processes
	$(BIN)/python -m pytest -n 2 --dist load research/tests

train: $(STAMP)  ## learn the policy over the FAMILIES' generated worlds, RUNS runs averaged; run again after an interruption, it resumes
	$(BIN)/blurnav train --config $(CONFIG) --family $(FAMILIES) --episodes $(EPISODES) --seed $(SEED) \
	  --runs $(RUNS) --workers 2 --runtime c --out $(POLICY_OUT) $(ROBOT_ARG)

compress: $(STAMP)  ## cluster the learned policy on its worlds (the fewest clusters, <= 8 per leg kind, within 1 % of its time) and generate the C header
	$(BIN)/blurnav compress --config $(CONFIG) --policy $(POLICY_OUT) --episodes 100 --seed $(SEED) \
	  --workers 2 --out $(CLUSTERS_OUT) --header $(NAV_POLICY_HEADER) \
	  --plot $(CLUSTERS_PLOT) $(ROBOT_ARG) $(COMPRESS_ARGS)

# the headline table: worlds like those learned over, every shipped scenario, and held-out
# families, 100 episodes each on seeds no learning or compression episode used
CHECK_FAMILIES ?= building grounds long maze
CHECK_SCENARIOS ?= hallway hallway_2m hallway_4m hallway_6m multi outdoor
building: $(STAMP)  ## the shipped cluster policy (C runtime) against the rules swept per world set and one rule for all (results/building)
	$(BIN)/blurnav check --config $(CONFIG) --clusters $(CLUSTERS_OUT) --family $(CHECK_FAMILIES) \
	  --scenario $(CHECK_SCENARIOS) --episodes 100 --seed 5001 --also learned:$(POLICY_OUT) \
	  --also learned:results/policy_hallway.json --workers 2 --out results/building $(ROBOT_ARG)

policy-hallway: $(STAMP)  ## the hallway-only policy make building compares with (configs/blurnav.toml, the hallway, seed 1)
	$(BIN)/blurnav train --episodes $(EPISODES) --seed $(SEED) --out results/policy_hallway.json

map: $(STAMP)  ## a policy learned and compressed on the office map's worlds (configs/families/office_map.toml), it and the shipped one against the rules swept there (results/map)
	$(BIN)/blurnav train --config $(CONFIG) --family office_map --episodes $(EPISODES) --seed $(SEED) \
	  --runs $(RUNS) --runs-dir build/map/runs --workers 2 --runtime c --out build/map/policy.json
	$(BIN)/blurnav compress --config $(CONFIG) --policy build/map/policy.json --episodes 100 \
	  --seed $(SEED) --workers 2 --out build/map/policy.clusters.json
	$(BIN)/blurnav check --config $(CONFIG) --clusters build/map/policy.clusters.json --family office_map \
	  --episodes 100 --seed 5001 --also clusters:$(CLUSTERS_OUT) --workers 2 --out results/map

sweep: $(STAMP)  ## constant and dual-mode baselines on hallway (Fig. 7a, 7c)
	$(BIN)/blurnav sweep --config $(CONFIG) --scenario hallway --episodes 100 --seed $(SEED) --runtime c \
	  --workers 2 --out results/sweep_hallway

reproduce: $(STAMP)  ## section 5 with K = 50 policies per cell, the paper's method (30 to 60 min on 2 cores)
	$(BIN)/blurnav reproduce --config $(PAPER_CONFIG) --policies 50 --workers 2 --runtime c \
	  --out results/reproduce

results: $(STAMP)  ## every main-job figure the README quotes, its tables and results/MANIFEST.sha256
	$(MAKE) sweep train
	$(BIN)/blurnav eval --config $(CONFIG) --policy learned:$(POLICY_OUT) --scenario hallway --episodes 100 --seed $(SEED) --workers 2 \
	  --json --animate results/learned_episode.gif > results/eval_learned.json
	$(MAKE) compress
	$(BIN)/blurnav eval --config $(CONFIG) --policy clusters:$(CLUSTERS_OUT) --scenario hallway --episodes 100 --seed $(SEED) --workers 2 \
	  --json > results/eval_clusters.json
	$(BIN)/blurnav eval --config $(CONFIG) --policy learned:$(POLICY_OUT) --scenario hallway --episodes 100 --seed 101 --workers 2 \
	  --json > results/eval_learned_101.json
	$(BIN)/blurnav eval --config $(CONFIG) --policy clusters:$(CLUSTERS_OUT) --scenario hallway --episodes 100 --seed 101 --workers 2 \
	  --json > results/eval_clusters_101.json
	$(BIN)/blurnav compare results/eval_clusters_101.json results/eval_learned_101.json
	$(BIN)/python -m tools.consistency > results/consistency.txt
	$(BIN)/python -m tools.parity > results/parity.txt
	$(MAKE) -s bench > results/bench.txt
	$(BIN)/python -m tools.readme_tables --write
	$(BIN)/python -m tools.manifest

hil: $(STAMP)  ## the cluster policy as a CAN node, 100 episodes, against blurnav eval
	$(BIN)/blurnav hil --config $(CONFIG) --policy clusters:$(CLUSTERS_OUT) --episodes 100 --seed $(SEED) --workers 2 \
	  --json > results/hil_clusters.json
	$(BIN)/blurnav compare results/hil_clusters.json results/eval_clusters.json
	$(BIN)/blurnav hil --config $(CONFIG) --policy clusters:$(CLUSTERS_OUT) --episodes 100 --seed 101 --workers 2 \
	  --json > results/hil_clusters_101.json
	$(BIN)/blurnav eval --config $(CONFIG) --policy clusters:$(CLUSTERS_OUT) --scenario hallway --episodes 100 --seed 101 --workers 2 \
	  --json > results/eval_clusters_101.json
	$(BIN)/blurnav compare results/hil_clusters_101.json results/eval_clusters_101.json
	$(MAKE) hil-cia402

hil-cia402: $(STAMP)  ## the same with CiA 402 drives (CANopen, sim/cia402.py), paired against blurnav eval
	$(BIN)/blurnav hil --config $(CONFIG) --policy clusters:$(CLUSTERS_OUT) --episodes 100 --seed 101 --workers 2 \
	  --motor-profile cia402 --json > results/hil_cia402_101.json
	$(BIN)/blurnav compare --paired results/hil_cia402_101.json results/eval_clusters_101.json

# the tests marked socketcan (HIL over vcan, the C SocketCAN program, the fault cases) in a Linux
# guest: Debian's kernel under QEMU with the host's root read-only over 9p (tools/guest.py), on
# one pytest-xdist worker per CPU, each with its own vcan interface
GUEST_PYTEST := .venv/bin/python -m pytest -p no:cacheprovider -o addopts= -q -rs -m socketcan -n auto
socketcan: $(STAMP)  ## the SocketCAN tests in a Linux guest with vcan (needs qemu-system-x86, linux-image-amd64, busybox-static)
	$(BIN)/python -m tools.socketcan prepare
	$(BIN)/python -m tools.guest run --timeout 1800 -- $(GUEST_PYTEST) tests/test_socketcan.py tests/test_can.py tests/test_cia402.py

compression: $(STAMP)  ## the shipped compression of policies learned with 16 seeds, on held-out worlds (a benchmark); X-means alone and 20 centres along d beside it, each both ways
	$(BIN)/python -m tools.compression --seeds 1-16 --json --out results/compression.md
	$(BIN)/python -m tools.compression --seeds 1-16 --refine none --compare --json \
	  --out results/compression_xmeans.md
	$(BIN)/python -m tools.compression --seeds 1-16 --set 'learning.rbf_counts=[20,3,4]' --compare \
	  --out results/compression_d20.md
	$(BIN)/python -m tools.compression --seeds 1-16 --set 'learning.rbf_counts=[20,3,4]' --refine none \
	  --compare --out results/compression_d20_xmeans.md

hil-memory: $(STAMP)  ## peak memory of HIL runs of 300 s, 3000 s and 30000 s (about 32 min)
	$(BIN)/python -m tools.hil_memory 300 3000 30000 --out results/hil_memory.txt

bench: $(STAMP)  ## throughput of the simulation, training and the runtime step
	$(BIN)/python -m tools.bench --config $(CONFIG)

# The C runtime builds and tests with a C compiler and make alone (runtime_c/Makefile)
runtime-c:  ## host build of the C runtime → runtime_c/build/libnav.a (the policy is data: bind a generated header's nav_policy_data at run time)
	$(MAKE) -C runtime_c lib CC=$(CC)

c-check:  ## the C tests in C (runtime_c/Makefile): the filter's property test (10^6 steps) and the node fuzzed under ASan + UBSan (10^7 frames)
	$(MAKE) -C runtime_c check CC=$(CC)

codec: $(STAMP)  ## regenerate runtime_c/codec/nav_can.{c,h} from protocol/blurnav.dbc (cantools; committed)
	$(BIN)/python -m blurnav.runtime_py.cbuild codec

# BOARD=mps2-an386 (QEMU's FPGA board, the on-target tests) or stm32f405 (STM32F4DISCOVERY,
# Netduino Plus 2, any STM32F405/407 with an 8 MHz crystal: docs/firmware.md)
BOARD ?= mps2-an386
FIRMWARE_ARGS = --board $(BOARD) --config $(CONFIG) $(if $(DRIVES),--drives $(DRIVES)) \
  $(if $(POLICY),--policy-header $(POLICY)) $(ROBOT_ARG)
# stm32f405: the node for a robot (blurnav firmware); mps2-an386: the on-target test image
firmware: $(STAMP)  ## cross-build for the Cortex-M4F board BOARD and its memory report
	$(if $(filter stm32f405,$(BOARD)),$(BIN)/blurnav firmware build $(FIRMWARE_ARGS),\
	  $(BIN)/python -m tools.firmware build --board $(BOARD))

firmware-test: $(STAMP)  ## BOARD's tests on QEMU (MPS2: on-target tests and a HIL episode)
	$(BIN)/python -m tools.firmware test --board $(BOARD) $(if $(DRIVES),--drives $(DRIVES))

# only the STM32F405 node is ever flashed: it is flash's board unless BOARD is said
flash: BOARD = stm32f405
flash: $(STAMP)  ## program BOARD=stm32f405 through an ST-LINK with OpenOCD (says so without a probe)
	@case "$(BOARD)" in stm32f405) ;; *) echo "flash: BOARD=$(BOARD) cannot be flashed; only" \
	  "BOARD=stm32f405 can (mps2-an386 is QEMU's test board: make firmware-test)" >&2; exit 2;; esac
	$(BIN)/blurnav firmware flash $(FIRMWARE_ARGS)

clean:  ## remove .venv and build/ (build/cache holds the probes' job caches)
	rm -rf $(VENV) build *.egg-info

include research/research.mk
