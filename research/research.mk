# Research probes: what the paper leaves open and why the shipped config is what it is. Each writes
# its tables under results/<probe>/ and its job cache under build/cache/<probe>/; docs/research/
# has one page per probe. Included by the Makefile.
R := $(BIN)/python -m research
K_SHIPPED ?= 50

.PHONY: reproduce-shipped transfer density ablation frontier budget oracle oracle-building iterates iterates-grid \
  midpoint robustness deep scaling sensitivity period family robot-ranges sweep-fine building-variants \
  leg-rule threshold-drivers all-results

reproduce-shipped: $(STAMP)  ## section 5 with the shipped config, K = 50 (30 to 60 min on 2 cores)
	$(BIN)/blurnav reproduce --policies $(K_SHIPPED) --workers 2 --runtime c --out results/reproduce_shipped

transfer: $(STAMP)  ## where reproduce-shipped's hallway policies lose in Tables 1-2 (after it)
	$(R).transfer --policies $(K_SHIPPED) --workers 2

density: $(STAMP)  ## the baselines swept at each landmark density of Table 1 (after reproduce-shipped)
	$(R).density --policies $(K_SHIPPED) --workers 2

ablation: $(STAMP)  ## the learner's open choices, 3 seeds each, from the paper's method
	$(R).ablation --config $(PAPER_CONFIG) --seeds 3 --workers 2

# the dual-mode thresholds every 0.1 nats, on the sweep's worlds and on held-out ones: does the
# sweep's 0.2-nat step find the best threshold?
FINE = $(shell $(BIN)/python -c "from blurnav.trainer.sweep import threshold_grid as g; \
  print(','.join(f'{t:g}' for t in g(-14, -4, 0.1)))")
sweep-fine: $(STAMP)  ## the dual-mode thresholds every 0.1 nats on worlds 1..100 and 101..200 (12 min)
	$(BIN)/blurnav sweep --scenario hallway --episodes 100 --seed 1 --constants 1 --thresholds=$(FINE) \
	  --workers 2 --runtime c --out build/cache/sweep_fine/worlds1
	$(BIN)/blurnav sweep --scenario hallway --episodes 100 --seed 101 --constants 1 \
	  --thresholds=$(FINE) --workers 2 --runtime c --out build/cache/sweep_fine/worlds101
	mkdir -p results/sweep_fine
	cp build/cache/sweep_fine/worlds1/sweep.md results/sweep_fine/worlds1.md
	cp build/cache/sweep_fine/worlds101/sweep.md results/sweep_fine/worlds101.md

frontier: $(STAMP)  ## hand-made policies over (d, phi, h) around the best dual-mode one (after sweep)
	$(R).frontier --workers 2

budget: $(STAMP)  ## the shipped learner at 500, 1000 and 2000 episodes, 8 seeds (after sweep)
	$(R).budget --seeds 8 --budgets 500 1000 2000 --workers 2

oracle: $(STAMP)  ## the blur-free floor, rules reading the true pose error, per-tick rules (after sweep)
	$(R).oracle --workers 2

oracle-building: $(STAMP)  ## rules reading the true pose error, and policies learned on each set alone, on make building's sets, against its rules (3 min, after building)
	$(R).oracle_building --workers 2

leg-rule: $(STAMP)  ## the dual-mode rule with a threshold per leg kind (a pair per side, three speeds), chosen on selection worlds, on make building's sets (6 min, after building)
	$(R).leg_rule --workers 2

threshold-drivers: $(STAMP)  ## which world features move the best dual-mode threshold, and what a threshold per group buys out of sample (1 min)
	$(R).threshold_drivers --workers 2

# the main job's learning changed one setting at a time, each learned, compressed and checked as
# `make train compress` and `blurnav check` do, on selection worlds (seeds 3001..3040, 40 per
# set) that neither learning, compression nor make building's table (seeds 5001..) uses; each
# variant's table (results/building_variants.md) holds it beside the shipped cluster policy,
# paired over the same episodes
BV_SETS := --family building grounds --scenario hallway hallway_2m hallway_4m hallway_6m multi outdoor
BV_NAMES := lost_discounted gamma_098 d_range_20 runs_4
BV_lost_discounted := --set 'learning.lost="discounted"'
BV_gamma_098 := --set learning.gamma=0.98
BV_d_range_20 := --set 'learning.d_range=[0.0,20.0]'
BV_RUNS_runs_4 := 4
define BV_RUN
	$(BIN)/blurnav train --config $(CONFIG) --family $(FAMILIES) --episodes $(EPISODES) --seed $(SEED) \
	  --runs $(or $(BV_RUNS_$(1)),$(RUNS)) --workers 2 --runtime c --out build/variants/$(1)/policy.json \
	  --runs-dir build/variants/$(1)/runs $(BV_$(1))
	$(BIN)/blurnav compress --config $(CONFIG) --policy build/variants/$(1)/policy.json --episodes 100 \
	  --seed $(SEED) --workers 2 --out build/variants/$(1)/policy.clusters.json $(BV_$(1))
	$(BIN)/blurnav check --config $(CONFIG) --clusters build/variants/$(1)/policy.clusters.json $(BV_SETS) \
	  --episodes 40 --seed 3001 --also clusters:$(CLUSTERS_OUT) --workers 2 --runtime c \
	  --out build/variants/$(1)/check $(BV_$(1))

endef
building-variants: $(STAMP)  ## the main job's learning, one setting changed per variant, on selection worlds beside the shipped policy (12 min)
	$(foreach v,$(BV_NAMES),$(call BV_RUN,$(v)))
	{ echo "# The main job with one learning setting changed (make building-variants)"; \
	  for v in $(BV_NAMES); do printf '\n# %s\n\n' "$$v"; cat build/variants/$$v/check/check.md; done; \
	} > results/building_variants.md

# the family policies' state told more of the mission: d to the destination along the path
# (over 0..30 m, 42 centres: the families' paths run to 48 m), or the last-leg flag; and h
# counted by the leg's room (open yards beside corridors); and each policy the mean of 8 runs
F := $(R).family --policies 8 --workers 2 --cache build/cache/family
F_PATH := --family-set 'learning.goal_distance="path"' --family-set 'learning.d_range=[0.0,30.0]' \
  --family-set 'learning.rbf_counts=[42,3,4]'
F_LAST := --family-set learning.last_leg=true
F_ROOM := --family-set learning.room=true
family: $(STAMP)  ## policies learned over the generated families against hallway-only ones and the per-family baselines (30 to 45 min)
	$(R).family --policies 8 --workers 2 --json
	$(F) --train-episodes 1500 --out results/family/e1500
	$(F) --families office narrow --out results/family/walled
	$(F) --families straight --out results/family/straight
	$(F) --families turns --out results/family/turns
	$(F) $(F_PATH) --out results/family/path
	$(F) $(F_PATH) --families turns --out results/family/path_turns
	$(F) $(F_LAST) --out results/family/last_leg
	$(F) $(F_LAST) --families turns --out results/family/last_leg_turns
	$(F) $(F_LAST) --families straight turns --eval-families office narrow yard \
	  --out results/family/last_leg_straight_turns
	$(F) $(F_LAST) --families straight turns yard --eval-families office narrow \
	  --out results/family/last_leg_straight_turns_yard
	$(F) $(F_LAST) $(F_ROOM) --families straight turns --eval-families office narrow yard \
	  --out results/family/room_straight_turns
	$(F) $(F_LAST) $(F_ROOM) --families straight turns yard --eval-families office narrow \
	  --out results/family/room_straight_turns_yard
	$(F) --ensemble 8 --families straight turns --eval-families office narrow yard \
	  --out results/family/mean8_straight_turns
	$(F) $(F_LAST) --ensemble 8 --families straight turns --eval-families office narrow yard \
	  --out results/family/mean8_last_leg_straight_turns
	$(F) $(F_LAST) $(F_ROOM) --ensemble 8 --families straight turns \
	  --eval-families office narrow yard --out results/family/mean8_room_straight_turns
	$(F) $(F_LAST) --ensemble 8 --families straight turns --eval-families office narrow yard \
	  --first-world 101 --out results/family/mean8_last_leg_straight_turns_101
	$(F) $(F_LAST) $(F_ROOM) --ensemble 8 --families straight turns \
	  --eval-families office narrow yard --first-world 101 \
	  --out results/family/mean8_room_straight_turns_101

# the shipped learner with 14 centres along d, the paper's 10 and the earlier 20, on the seeds and
# worlds the variants were chosen on (training seeds 1..8, worlds 1..100) and on two sets that
# took no part in it; the grid along d on make reproduce-shipped's training seeds
P := $(R).period --seeds 8 --workers 2
P_FRESH := --first-seed 9 --first-world 101
P_THIRD := --first-seed 17 --first-world 201
P_GRIDS := --d-centres 14 10 20
P_D20 := --set 'learning.rbf_counts=[20,3,4]'
K50 := --seeds 50 --first-seed 1000 --periods 0.2 --per-decision
period: $(STAMP)  ## the learner at decision periods 0.5, 0.2 and 0.1 s with its discount per second, 8 seeds on three sets of seeds and worlds, and its grid, exploration and budget varied (25 to 60 min)
	$(P) $(P_GRIDS) --json
	$(P) $(P_GRIDS) $(P_FRESH) --out results/period/fresh
	$(P) $(P_GRIDS) $(P_THIRD) --out results/period/third
	$(P) --seeds 48 --periods 0.2 --per-decision --d-centres 14 20 --out results/period/k48
	$(P) $(K50) --d-centres 12 14 16 18 20 --out results/period/dgrid
	$(P) $(K50) --d-centres 14 20 --first-world 101 --out results/period/dgrid_101
	$(P) --periods 0.2 --per-decision --set 'learning.rbf_counts=[10,3,10]' --out results/period/h10
	$(P) --periods 0.2 --per-decision --set 'learning.rbf_counts=[30,3,4]' --out results/period/d30
	$(P) $(P_D20) --periods 0.2 --per-decision --train-episodes 1500 --out results/period/e1500
	$(P) --periods 0.2 0.1 --per-decision --set 'learning.rbf_counts=[20,5,4]' --out results/period/p5
	$(P) --periods 0.2 0.1 --per-decision --set 'learning.rbf_counts=[20,5,4]' $(P_FRESH) \
	  --out results/period/p5_fresh
	$(P) --periods 0.2 0.1 --per-decision --set 'learning.rbf_counts=[20,3,8]' --out results/period/h8
	$(P) --periods 0.2 0.1 --per-decision --set 'learning.rbf_counts=[20,3,8]' $(P_FRESH) \
	  --out results/period/h8_fresh
	$(P) $(P_D20) --periods 0.2 0.1 --per-decision --set learning.rbf_width=0.75 --out results/period/w75
	$(P) $(P_D20) --periods 0.2 0.1 --per-decision --set learning.rbf_width=0.75 $(P_FRESH) \
	  --out results/period/w75_fresh
	$(P) $(P_D20) --periods 0.2 --per-decision --set learning.epsilon=0.0413 --out results/period/eps
	$(P) $(P_D20) --periods 0.2 --per-decision --set learning.epsilon=0.0413 $(P_FRESH) \
	  --out results/period/eps_fresh
	$(P) $(P_D20) --periods 0.2 --per-decision --set 'learning.h_range=[-13.0,-4.0]' --out results/period/h134
	$(P) $(P_D20) --periods 0.2 --per-decision --set 'learning.h_range=[-13.0,-4.0]' $(P_FRESH) \
	  --out results/period/h134_fresh

robot-ranges: $(STAMP)  ## learned over a robot file's [ranges] against learned at its point estimate, on robots drawn from the ranges (about 15 min)
	$(R).robot_ranges --policies 4 --workers 2

sensitivity: $(STAMP)  ## learned against the re-swept baselines over sensor noise x camera footprint (3 to 15 min)
	$(R).sensitivity --policies 8 --workers 2

# which weights of a run to ship (last, or the mean of the last N), at RBF width 1 and 0.5, from the
# paper's method; then with re-localization on, on other worlds, and with a finer entropy grid
iterates: $(STAMP)  ## which weights of a Sarsa run to ship
	$(R).iterates --config $(PAPER_CONFIG) --workers 2
	$(R).iterates --config $(PAPER_CONFIG) --widths 0.5 1.0 \
	  --set filter.recover_frames=10 --out results/iterates/recover --workers 2
	$(R).iterates --config $(PAPER_CONFIG) --widths 0.5 \
	  --set filter.recover_frames=10 --eval-seed 101 --out results/iterates/recover_heldout --workers 2
	$(R).iterates --config $(PAPER_CONFIG) --widths 0.5 \
	  --set filter.recover_frames=10 --set learning.rbf_counts=[10,3,6] \
	  --out results/iterates/explore_grid --workers 2
	$(MAKE) iterates-grid

# the shipped config's trace kind x the entropy range of the RBF grid (width 0.5, mean of the last
# 300), on worlds 1..60 and 101..160; and a 1.0 s decision period
IT := $(R).iterates --widths 0.5 --windows 300 --workers 2
REPLACING := --set 'learning.traces="replacing"'
H16 := --set 'learning.h_range=[-16.0,-2.0]'
H12 := --set 'learning.h_range=[-12.0,-3.0]'
H135 := --set 'learning.h_range=[-13.5,-4.5]'
iterates-grid: $(STAMP)  ## trace kinds x entropy ranges of the RBF grid
	$(IT) $(REPLACING) $(H16) --out results/iterates/replacing_h16
	$(IT) $(H16) --out results/iterates/trueonline_h16
	$(IT) $(REPLACING) $(H12) --out results/iterates/replacing_h12
	$(IT) $(H12) --out results/iterates/trueonline_h12
	$(IT) $(REPLACING) $(H12) --eval-seed 101 --out results/iterates/replacing_h12_heldout
	$(IT) $(H12) --eval-seed 101 --out results/iterates/trueonline_h12_heldout
	$(IT) $(REPLACING) $(H16) --set 'learning.rbf_counts=[5,3,4]' --out results/iterates/replacing_h16_d5
	$(IT) $(H135) --out results/iterates/h135
	$(IT) $(H135) --eval-seed 101 --out results/iterates/h135_heldout
	$(IT) --set 'learning.h_range=[-14.0,-5.0]' --out results/iterates/h14_5
	$(IT) --set 'learning.h_range=[-13.0,-4.0]' --out results/iterates/h13_4
	$(IT) --set 'learning.h_range=[-13.0,-5.0]' --set 'learning.rbf_counts=[10,3,5]' \
	  --out results/iterates/h13_5c5
	$(IT) $(H12) --set policy.decision_period=1.0 --out results/iterates/decision1

# the hallway job (configs/blurnav.toml) with the shipped entropy range named explicitly; its
# policy and its cluster policies at h weight 1 and 3, evaluated on worlds 1..100 and 101..200
# (policies are caches)
MID := build/cache/midpoint
HALLWAY_CONFIG := configs/blurnav.toml
midpoint: $(STAMP)  ## the hallway job's policy and its compression on two sets of worlds; make compression's policies at h weight 1
	@mkdir -p $(MID) results/midpoint
	$(BIN)/blurnav train --config $(HALLWAY_CONFIG) $(H135) --episodes $(EPISODES) --seed $(SEED) \
	  --out $(MID)/policy_hallway.json
	for s in 1 101; do $(BIN)/blurnav eval --config $(HALLWAY_CONFIG) $(H135) --policy learned:$(MID)/policy_hallway.json \
	  --episodes 100 --seed $$s --workers 2 --json > results/midpoint/eval_learned_$$s.json || exit 1; done
	for w in 1 3; do \
	  $(BIN)/blurnav compress --config $(HALLWAY_CONFIG) $(H135) --policy $(MID)/policy_hallway.json --episodes 100 \
	    --seed $(SEED) --h-weight $$w --clusters 12 --out $(MID)/clusters_h$$w.json || exit 1; \
	  for s in 1 101; do $(BIN)/blurnav eval --config $(HALLWAY_CONFIG) $(H135) --policy clusters:$(MID)/clusters_h$$w.json \
	    --episodes 100 --seed $$s --workers 2 --json > results/midpoint/eval_clusters_h$${w}_$$s.json || exit 1; done; \
	done
	$(BIN)/python -m tools.compression --seeds 1-16 --h-weight 1 --compare --out results/midpoint/compression_h1.md

robustness: $(STAMP)  ## the main policy under 10 % landmark mismatches, with and without the gate
	$(BIN)/blurnav eval --config $(CONFIG) --policy learned:$(POLICY_OUT) --scenario hallway --episodes 100 --seed $(SEED) --workers 2 \
	  --set world.mismatch_rate=0.1 --json > results/robustness_gate.json
	$(BIN)/blurnav eval --config $(CONFIG) --policy learned:$(POLICY_OUT) --scenario hallway --episodes 100 --seed $(SEED) --workers 2 \
	  --set world.mismatch_rate=0.1 --set filter.gate_chi2=0 --json > results/robustness_nogate.json
	$(BIN)/blurnav compare results/robustness_gate.json results/robustness_nogate.json

deep: $(STAMP)  ## DQN against Sarsa(lambda) on the same environment (installs the deep extra)
	$(BIN)/python -m pip install -q -r requirements-deep.txt
	$(R).deep --sarsa results/policy_hallway.json --out results/deep

# after a reproduction: its cache gives the projection's work (make reproduce's by default)
SCALING_CACHE ?= build/cache/reproduce
SCALING_K ?= 50
scaling: $(STAMP)  ## ticks/s per worker and parallel efficiency on 1 and 2 workers and dask; make reproduce's projected wall time on N machines
	$(BIN)/python -m tools.scaling --cache $(SCALING_CACHE) --policies $(SCALING_K)

all-results: $(STAMP)  ## every result the docs quote, in dependency order (many hours)
	$(MAKE) results policy-hallway building map compression hil hil-cia402 robustness sweep-fine frontier oracle \
	  midpoint budget ablation iterates iterates-grid deep sensitivity period family robot-ranges firmware-test \
	  reproduce scaling reproduce-shipped transfer density oracle-building building-variants leg-rule \
	  threshold-drivers hil-memory
	$(BIN)/python -m tools.readme_tables --write
	$(BIN)/python -m tools.manifest
