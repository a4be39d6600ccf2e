# runtime_c on its own: a C99 compiler and make, nothing else (no Python, no generator: the CAN
# codec in codec/ is committed; `make codec` at the top level regenerates it from the DBC).
#
#   make lib      $(BUILD)/libnav.a: the runtime and the CAN codec, strict flags (strict.flags)
#   make check    the C tests in C: the filter's property test (float and double), the node
#                 fuzzed under ASan + UBSan with random, E2E-valid and bit-flipped frames (both
#                 motor profiles), and closed-loop traffic with rare corruption
#   make clean
#
# CC, CFLAGS (default -O2), BUILD (default build) and the test sizes below may be overridden.

CC       ?= cc
CFLAGS   ?= -O2
BUILD    ?= build
STRICT   := $(shell cat strict.flags)
SAN      := -fsanitize=address,undefined -fno-sanitize-recover=all
FIXTURE  := $(CURDIR)/fixtures/nav_policy_data.h
PROP_STEPS    ?= 1000000
FUZZ_FRAMES   ?= 10000000
FUZZ_CIA402   ?= 1000000
TRAFFIC_TICKS ?= 1000000

SRC := $(wildcard src/*.c)
OBJ := $(patsubst src/%.c,$(BUILD)/obj/%.o,$(SRC)) $(BUILD)/obj/nav_can.o
HDR := $(wildcard include/*.h) codec/nav_can.h

.PHONY: lib check clean

lib: $(BUILD)/libnav.a

$(BUILD)/libnav.a: $(OBJ)
	ar rcs $@ $^

$(BUILD)/obj/nav_can.o: codec/nav_can.c codec/nav_can.h
	@mkdir -p $(dir $@)
	$(CC) $(STRICT) $(CFLAGS) -Icodec -c $< -o $@

$(BUILD)/obj/%.o: src/%.c $(HDR)
	@mkdir -p $(dir $@)
	$(CC) $(STRICT) $(CFLAGS) -Iinclude -Icodec -c $< -o $@

$(BUILD)/check/prop_ukf_%: tests/prop_ukf.c src/nav_ukf.c src/nav_status.c $(HDR)
	@mkdir -p $(dir $@)
	$(CC) $(STRICT) -O2 $(if $(filter double,$*),-DNAV_REAL_DOUBLE) -Iinclude \
	  tests/prop_ukf.c src/nav_ukf.c src/nav_status.c -lm -o $@

$(BUILD)/check/fuzz_%: tests/fuzz_%.c tests/fuzz_params.h $(SRC) codec/nav_can.c $(HDR) $(FIXTURE)
	@mkdir -p $(dir $@)
	$(CC) -std=c99 -O1 -g $(SAN) -Iinclude -Icodec -Itests -DNAV_POLICY_DATA='"$(FIXTURE)"' \
	  $< $(SRC) codec/nav_can.c -lm -o $@

check: $(BUILD)/check/prop_ukf_float $(BUILD)/check/prop_ukf_double $(BUILD)/check/fuzz_node \
  $(BUILD)/check/fuzz_traffic
	$(BUILD)/check/prop_ukf_float $(PROP_STEPS) 1
	$(BUILD)/check/prop_ukf_double $(PROP_STEPS) 1
	$(BUILD)/check/fuzz_node $(FUZZ_FRAMES) 7
	$(BUILD)/check/fuzz_node $(FUZZ_CIA402) 8 cia402
	$(BUILD)/check/fuzz_traffic $(TRAFFIC_TICKS) 7

clean:
	rm -rf $(BUILD)
