# runtime_c on its own: a C99 compiler and make, nothing else (no Python, no generator: the CAN
# codec in codec/ is committed; `make codec` at the top level regenerates it from the DBC).
#
#   make lib      $(BUILD)/libnav.a: the runtime and the CAN codec, strict flags (strict.flags)
#   make check    the C tests in C: the filter's property test (float and double), the node
#                 fuzzed under ASan + UBSan with random, E2E-valid and bit-flipped frames (both
#                 motor profiles), and closed-loop traffic with rare corruption
#   make firmware BOARD=stm32f405 PARAMS=nav_params.h POLICY=nav_policy_data.h [CIA402=1]
#                 $(BUILD)/stm32f405/blurnav_node.elf and .bin: the node for an STM32F405/407
#                 board (arm-none-eabi-gcc, newlib-nano); CIA402=1 compiles the CiA 402 master in
#   make flash    the same, then programs it through an ST-LINK (OpenOCD: program, verify, reset)
#   make socketcan PARAMS=… POLICY=…
#                 $(BUILD)/nav_socketcan: the node on a Linux SocketCAN interface (linux/)
#   make clean
#
# PARAMS is the node's parameter header (`blurnav header --params nav_params.h [--drives FILE]`),
# POLICY the policy header (`make compress` writes generated/nav_policy_data.h; fixtures/ holds
# the tests' fixture): both are named, never guessed. CC, CFLAGS (default -O2), BUILD (default
# build) and the test sizes below may be overridden.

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

.PHONY: lib check firmware flash socketcan clean

BOARD   ?= stm32f405
CIA402  ?= 0
ARM_CC  ?= arm-none-eabi-gcc
CPU     := -mcpu=cortex-m4 -mthumb -mfloat-abi=hard -mfpu=fpv4-sp-d16
# the strict flags optimized for size, with dead-code sections and each function's stack use
# (the memory report's)
FW_CFLAGS = $(STRICT) -Os -ffunction-sections -fdata-sections -fstack-usage -fcallgraph-info=su
FW_OUT  := $(BUILD)/$(BOARD)$(if $(filter 1,$(CIA402)),_cia402)$(if $(FW_QEMU),_qemu)
FW_INC  = -I$(CURDIR)/include -I$(CURDIR)/codec -I$(dir $(abspath $(PARAMS))) -I$(CURDIR)/board/$(BOARD)
FW_DEF  = -DNAV_POLICY_DATA='"$(abspath $(POLICY))"' -DNAV_CIA402=$(CIA402) $(if $(FW_QEMU),-DFW_QEMU)
FW_RT   := $(SRC) codec/nav_can.c
FW_BRD  := fw_main nav_bxcan

need = $(if $(PARAMS),,$(error PARAMS=: the node's parameter header (blurnav header --params nav_params.h)))$(if $(POLICY),,$(error POLICY=: the policy header (make compress writes generated/nav_policy_data.h)))$(if $(filter $(notdir $(PARAMS)),nav_params.h),,$(error PARAMS=$(PARAMS): the file must be called nav_params.h (the board includes it by that name)))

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

firmware:
	$(need)
	$(if $(wildcard board/$(BOARD)/fw_main.c),,$(error BOARD=$(BOARD): no node program in board/ (stm32f405)))
	@mkdir -p $(FW_OUT)
	cd $(FW_OUT) && for f in $(addprefix $(CURDIR)/,$(FW_RT)); do \
	  $(ARM_CC) $(CPU) $(FW_CFLAGS) $(FW_INC) $(FW_DEF) -c $$f -o $$(basename $${f%.c}).o || exit 1; done
	cd $(FW_OUT) && $(ARM_CC) $(CPU) $(filter-out -Wpedantic,$(FW_CFLAGS)) $(FW_INC) $(FW_DEF) \
	  -c $(CURDIR)/board/$(BOARD)/startup.c -o b_startup.o
	cd $(FW_OUT) && for n in $(FW_BRD); do \
	  $(ARM_CC) $(CPU) $(FW_CFLAGS) $(FW_INC) $(FW_DEF) -c $(CURDIR)/board/$(BOARD)/$$n.c -o b_$$n.o || exit 1; done
	$(ARM_CC) $(CPU) -nostartfiles -T board/$(BOARD)/$(BOARD).ld --specs=nano.specs \
	  --specs=nosys.specs -Wl,--gc-sections $(FW_OUT)/b_startup.o $(addprefix $(FW_OUT)/b_,$(addsuffix .o,$(FW_BRD))) \
	  $(patsubst %.c,$(FW_OUT)/%.o,$(notdir $(FW_RT))) \
	  -Wl,--start-group -lc_nano -lm -lgcc -Wl,--end-group -Wl,-Map=$(FW_OUT)/blurnav_node.map \
	  -o $(FW_OUT)/blurnav_node.elf
	arm-none-eabi-objcopy -O binary $(FW_OUT)/blurnav_node.elf $(FW_OUT)/blurnav_node.bin

flash: firmware
	openocd -f interface/stlink.cfg -f target/stm32f4x.cfg \
	  -c "program $(abspath $(FW_OUT))/blurnav_node.elf verify reset exit"

socketcan:
	$(need)
	@mkdir -p $(BUILD)
	$(CC) $(STRICT) -D_DEFAULT_SOURCE $(CFLAGS) -Iinclude -Icodec -I$(dir $(abspath $(PARAMS))) \
	  -DNAV_POLICY_DATA='"$(abspath $(POLICY))"' linux/nav_socketcan.c $(SRC) codec/nav_can.c \
	  -lm -o $(BUILD)/nav_socketcan

clean:
	rm -rf $(BUILD)
