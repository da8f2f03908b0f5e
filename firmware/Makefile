# mrseat firmware build (driven by `mrseat fw build|size`; usable directly: `make -C firmware host`).
#
#   host        build/host/libmrseat.so: core + gen + port/common + port/host/mrs_host.c, loaded with ctypes
#               (--impl c), and build/host/mrseat-node (host-node)
#   host-node   build/host/mrseat-node: the host firmware executable (CAN over UDP or SocketCAN)
#   host-tests  build and run tests/*.c under AddressSanitizer + UndefinedBehaviorSanitizer
#   stm32f405   build/stm32f405/mrseat.elf + .bin (+ .map) for the STM32F405 (Cortex-M4F), sealed (image size + CRC)
#   size        arm-none-eabi-size of the core + generated objects and of the whole image
#   cppcheck    static analysis of core + gen + port
#   fuzz        libFuzzer targets tests/fuzz/*.c (clang), each run FUZZ_SECONDS on a copy of its seed corpus
#   clean       remove build/
#
# Variables a caller may set: BUILD (output directory), GEN_DIR (generated units), HOST_CC, ARM_PREFIX,
# ARM_OPT (cross optimisation, default -Os), ARM_LDEXTRA (extra link flags of the image), FUZZ_CC (clang),
# FUZZ_SECONDS (per fuzzer, default 20), SEAL_PYTHON (runs tools/seal_image.py; default the venv's python, else
# python3).

FW_DIR := $(patsubst %/,%,$(dir $(abspath $(lastword $(MAKEFILE_LIST)))))
CORE_DIR ?= $(FW_DIR)/core
GEN_DIR ?= $(FW_DIR)/gen
BUILD ?= $(FW_DIR)/build
HOST_PORT := $(FW_DIR)/port/host
COMMON_PORT := $(FW_DIR)/port/common
STM32_PORT := $(FW_DIR)/port/stm32f405
TEST_DIR := $(FW_DIR)/tests

HOST_CC ?= gcc
ARM_PREFIX ?= arm-none-eabi-
ARM_CC := $(ARM_PREFIX)gcc
ARM_SIZE := $(ARM_PREFIX)size
ARM_OBJCOPY := $(ARM_PREFIX)objcopy
CPPCHECK ?= cppcheck

# The warning set of both compilers (ARCHITECTURE.md, conventions). -ffp-contract=off: no fused multiply-add,
# so the C and the float32 Python mirror round the same way. -fno-math-errno: sqrtf and fabsf become single
# instructions (vsqrt.f32 / sqrtss) instead of library calls that may set errno (pulling newlib's reentrancy
# struct into RAM on the board); the results are the same correctly rounded values.
CSTD := -std=c99
WARN := -Wall -Wextra -Werror -Wconversion -Wdouble-promotion -Wshadow -pedantic
FPFLAGS := -ffp-contract=off -fno-math-errno
DEPFLAGS = -MMD -MP
# gen/mavlink: the header-only MAVLink C of `mrseat codegen` (config/mavlink/mrseat.xml), included by
# port/common/mrs_mavlink.h alone, which switches off around that include the diagnostics the mavgen headers do not
# pass (-Wpedantic, -Wconversion, -Wsign-conversion, -Wfloat-conversion,
# -Waddress-of-packed-member); everything else keeps the full set.
INC := -I$(CORE_DIR) -I$(GEN_DIR) -I$(COMMON_PORT) -I$(GEN_DIR)/mavlink

CORE_SRCS := $(wildcard $(CORE_DIR)/*.c)
GEN_SRCS := $(wildcard $(GEN_DIR)/*.c)
COMMON_SRCS := $(wildcard $(COMMON_PORT)/*.c)
HOST_SRCS := $(HOST_PORT)/mrs_host.c
HOST_NODE_SRCS := $(HOST_PORT)/mrs_node_main.c
STM32_SRCS := $(wildcard $(STM32_PORT)/*.c)
TEST_SRCS := $(wildcard $(TEST_DIR)/*.c)
LDSCRIPT := $(STM32_PORT)/stm32f405.ld

GEN_REQUIRED := $(GEN_DIR)/mrs_params_gen.h $(GEN_DIR)/mrs_params_gen.c $(GEN_DIR)/mrs_lut_gen.c
ifeq ($(filter clean,$(MAKECMDGOALS)),)
  ifneq ($(words $(wildcard $(GEN_REQUIRED))),$(words $(GEN_REQUIRED)))
    $(error $(GEN_DIR) lacks $(notdir $(GEN_REQUIRED)): run `mrseat codegen` first)
  endif
endif

# ---------------------------------------------------------------- host shared library
HOST_CFLAGS := $(CSTD) -O2 -fPIC $(FPFLAGS) $(WARN) $(INC)
HOST_OBJ := $(BUILD)/host/obj
HOST_OBJS := $(patsubst $(CORE_DIR)/%.c,$(HOST_OBJ)/core/%.o,$(CORE_SRCS)) \
             $(patsubst $(GEN_DIR)/%.c,$(HOST_OBJ)/gen/%.o,$(GEN_SRCS)) \
             $(patsubst $(COMMON_PORT)/%.c,$(HOST_OBJ)/common/%.o,$(COMMON_SRCS)) \
             $(patsubst $(HOST_PORT)/%.c,$(HOST_OBJ)/port/%.o,$(HOST_SRCS))
HOST_LIB := $(BUILD)/host/libmrseat.so
# The executable links the same objects as the library minus mrs_host.o (the ctypes helpers).
HOST_NODE_OBJS := $(filter-out $(HOST_OBJ)/port/%,$(HOST_OBJS)) \
                  $(patsubst $(HOST_PORT)/%.c,$(HOST_OBJ)/port/%.o,$(HOST_NODE_SRCS))
HOST_NODE := $(BUILD)/host/mrseat-node

.PHONY: all host host-node host-tests stm32f405 size cppcheck clean
all: host

host: $(HOST_LIB) $(HOST_NODE)

host-node: $(HOST_NODE)

# Linked under a temporary name and renamed: a process that has the library loaded keeps its copy.
$(HOST_LIB): $(HOST_OBJS)
	$(HOST_CC) -shared -o $@.tmp $^ -lm
	mv -f $@.tmp $@

# Same: a running node keeps its executable.
$(HOST_NODE): $(HOST_NODE_OBJS)
	$(HOST_CC) -o $@.tmp $^ -lm
	mv -f $@.tmp $@

$(HOST_OBJ)/core/%.o: $(CORE_DIR)/%.c
	@mkdir -p $(@D)
	$(HOST_CC) $(HOST_CFLAGS) $(DEPFLAGS) -c $< -o $@
$(HOST_OBJ)/gen/%.o: $(GEN_DIR)/%.c
	@mkdir -p $(@D)
	$(HOST_CC) $(HOST_CFLAGS) $(DEPFLAGS) -c $< -o $@
$(HOST_OBJ)/common/%.o: $(COMMON_PORT)/%.c
	@mkdir -p $(@D)
	$(HOST_CC) $(HOST_CFLAGS) $(DEPFLAGS) -c $< -o $@
$(HOST_OBJ)/port/%.o: $(HOST_PORT)/%.c
	@mkdir -p $(@D)
	$(HOST_CC) $(HOST_CFLAGS) $(DEPFLAGS) -c $< -o $@

# ---------------------------------------------------------------- host unit tests (ASan + UBSan)
# float-cast-overflow is UB that -fsanitize=undefined leaves out in GCC: a float out of range (or NaN) cast to
# an integer type.
SAN := -fsanitize=address,undefined,float-cast-overflow -fno-sanitize-recover=all -fno-omit-frame-pointer -g
# The board's register-block drivers (no intrinsics) are tested on the host against blocks in RAM.
DRIVER_SRCS := $(STM32_PORT)/mrs_bxcan.c $(STM32_PORT)/mrs_timers.c $(STM32_PORT)/mrs_adc.c
TEST_CFLAGS := $(CSTD) -O1 $(FPFLAGS) $(WARN) $(INC) -I$(STM32_PORT) -I$(TEST_DIR) $(SAN)
TEST_OBJ := $(BUILD)/host-tests-obj
TEST_LIB_OBJS := $(patsubst $(CORE_DIR)/%.c,$(TEST_OBJ)/core/%.o,$(CORE_SRCS)) \
                 $(patsubst $(GEN_DIR)/%.c,$(TEST_OBJ)/gen/%.o,$(GEN_SRCS)) \
                 $(patsubst $(COMMON_PORT)/%.c,$(TEST_OBJ)/common/%.o,$(COMMON_SRCS)) \
                 $(patsubst $(STM32_PORT)/%.c,$(TEST_OBJ)/driver/%.o,$(DRIVER_SRCS))
TEST_BINS := $(patsubst $(TEST_DIR)/%.c,$(BUILD)/host-tests/%,$(TEST_SRCS))

host-tests: $(TEST_BINS)
	@status=0; for t in $(TEST_BINS); do \
	  echo "== $$t"; ASAN_OPTIONS=detect_leaks=1:abort_on_error=0 UBSAN_OPTIONS=print_stacktrace=1 $$t || status=1; \
	done; exit $$status

$(BUILD)/host-tests/%: $(TEST_DIR)/%.c $(TEST_LIB_OBJS)
	@mkdir -p $(@D)
	$(HOST_CC) $(TEST_CFLAGS) $(DEPFLAGS) -o $@ $< $(TEST_LIB_OBJS) -lm

$(TEST_OBJ)/core/%.o: $(CORE_DIR)/%.c
	@mkdir -p $(@D)
	$(HOST_CC) $(TEST_CFLAGS) $(DEPFLAGS) -c $< -o $@
$(TEST_OBJ)/gen/%.o: $(GEN_DIR)/%.c
	@mkdir -p $(@D)
	$(HOST_CC) $(TEST_CFLAGS) $(DEPFLAGS) -c $< -o $@
$(TEST_OBJ)/common/%.o: $(COMMON_PORT)/%.c
	@mkdir -p $(@D)
	$(HOST_CC) $(TEST_CFLAGS) $(DEPFLAGS) -c $< -o $@
$(TEST_OBJ)/driver/%.o: $(STM32_PORT)/%.c
	@mkdir -p $(@D)
	$(HOST_CC) $(TEST_CFLAGS) $(DEPFLAGS) -c $< -o $@

# ---------------------------------------------------------------- STM32F405 image
ARCH := -mcpu=cortex-m4 -mthumb -mfpu=fpv4-sp-d16 -mfloat-abi=hard
# -Os: the board runs one step in a few microseconds at 168 MHz, flash is the budget (core + gen <= 16 KB);
# the arithmetic is the same IEEE float32 at any optimisation level (no contraction, no fast-math).
ARM_OPT ?= -Os
ARM_CFLAGS := $(ARCH) $(CSTD) $(ARM_OPT) $(FPFLAGS) $(WARN) $(INC) -ffunction-sections -fdata-sections -fno-common
# No heap: every allocator entry point is wrapped and no __wrap_* is defined, so an image that pulls in
# malloc (printf, strdup, ...) fails to link with "undefined reference to __wrap_malloc".
NO_HEAP := malloc free calloc realloc _malloc_r _free_r _calloc_r _realloc_r _sbrk
ARM_LDFLAGS := $(ARCH) -T$(LDSCRIPT) -nostartfiles --specs=nano.specs -Wl,--gc-sections -Wl,--build-id=sha1 \
               -Wl,-Map=$(BUILD)/stm32f405/mrseat.map $(foreach f,$(NO_HEAP),-Wl,--wrap=$(f))
ARM_LDEXTRA ?=
ARM_OBJ := $(BUILD)/stm32f405/obj
ARM_CORE_GEN_OBJS := $(patsubst $(CORE_DIR)/%.c,$(ARM_OBJ)/core/%.o,$(CORE_SRCS)) \
                     $(patsubst $(GEN_DIR)/%.c,$(ARM_OBJ)/gen/%.o,$(GEN_SRCS))
# port/common is linked into the image (and dropped by --gc-sections while the board's main does not call it);
# it is not part of the core + generated budget that `size` reports first.
ARM_COMMON_OBJS := $(patsubst $(COMMON_PORT)/%.c,$(ARM_OBJ)/common/%.o,$(COMMON_SRCS))
ARM_PORT_OBJS := $(patsubst $(STM32_PORT)/%.c,$(ARM_OBJ)/port/%.o,$(STM32_SRCS))
ELF := $(BUILD)/stm32f405/mrseat.elf
BIN := $(BUILD)/stm32f405/mrseat.bin

# The image header (port/stm32f405/mrs_image.h) gets its size and CRC after linking: tools/seal_image.py (standard
# library only) seals the ELF in place with objcopy --update-section and writes the sealed .bin; the ELF is linked
# under a temporary name and renamed once sealed, so mrseat.elf is never an unsealed image.
SEAL := $(FW_DIR)/tools/seal_image.py
SEAL_PYTHON ?= $(if $(wildcard $(FW_DIR)/../.venv/bin/python),$(FW_DIR)/../.venv/bin/python,python3)

stm32f405: $(ELF) $(BIN)

$(ELF): $(ARM_CORE_GEN_OBJS) $(ARM_COMMON_OBJS) $(ARM_PORT_OBJS) $(LDSCRIPT) $(SEAL)
	$(ARM_CC) $(ARM_LDFLAGS) $(ARM_LDEXTRA) -o $@.tmp $(ARM_PORT_OBJS) $(ARM_COMMON_OBJS) $(ARM_CORE_GEN_OBJS) -lm -lc -lgcc
	$(SEAL_PYTHON) $(SEAL) --objcopy $(ARM_OBJCOPY) --bin $(BIN) $@.tmp
	mv -f $@.tmp $@
# Written by the seal step; regenerated from the sealed ELF if it goes missing.
$(BIN): $(ELF)
	$(ARM_OBJCOPY) -O binary $< $@

$(ARM_OBJ)/core/%.o: $(CORE_DIR)/%.c
	@mkdir -p $(@D)
	$(ARM_CC) $(ARM_CFLAGS) $(DEPFLAGS) -c $< -o $@
$(ARM_OBJ)/gen/%.o: $(GEN_DIR)/%.c
	@mkdir -p $(@D)
	$(ARM_CC) $(ARM_CFLAGS) $(DEPFLAGS) -c $< -o $@
$(ARM_OBJ)/common/%.o: $(COMMON_PORT)/%.c
	@mkdir -p $(@D)
	$(ARM_CC) $(ARM_CFLAGS) $(DEPFLAGS) -c $< -o $@
$(ARM_OBJ)/port/%.o: $(STM32_PORT)/%.c
	@mkdir -p $(@D)
	$(ARM_CC) $(ARM_CFLAGS) $(DEPFLAGS) -c $< -o $@

# The controller state is owned by the caller (the port), not by core or gen: a probe object holding one
# mrs_state_t gives its size on the target as its bss.
STATE_PROBE := $(ARM_OBJ)/state_probe.o
$(STATE_PROBE): $(CORE_DIR)/mrs_core.h $(CORE_DIR)/mrs_params.h $(GEN_DIR)/mrs_params_gen.h $(CORE_DIR)/mrs_lut.h
	@mkdir -p $(@D)
	@printf '#include "mrs_core.h"\nmrs_state_t mrs_probe_state;\n' | $(ARM_CC) $(ARM_CFLAGS) -x c -c - -o $@

# Berkeley format; `mrseat fw size` reads the "(TOTALS)" line of the first table, the image line and the
# state probe line.
size: $(ELF) $(STATE_PROBE)
	@echo "core + generated objects:"
	@$(ARM_SIZE) -t $(ARM_CORE_GEN_OBJS)
	@echo "image:"
	@$(ARM_SIZE) $(ELF)
	@echo "controller state (sizeof mrs_state_t as bss):"
	@$(ARM_SIZE) $(STATE_PROBE)

# ---------------------------------------------------------------- static analysis
# No suppression is needed for the cantools output as generated today (cantools 45); if a future cantools
# version trips a style check, suppress that check for $(GEN_DIR)/mrs_can_gen.c only, here, with the reason.
# The mavgen headers (gen/mavlink, included by port/common/mrs_mavlink.h) are read, so the files that include them are
# analysed with the real MAVLink types, but nothing is reported inside them: upstream code that trips uninitvar,
# invalidPointerCast and knownConditionTrueFalse. -j4: the files that include them are read in parallel.
CPPCHECK_FLAGS := --std=c99 --enable=warning,style,performance,portability --error-exitcode=1 --inline-suppr \
                  --quiet -I$(CORE_DIR) -I$(GEN_DIR) -I$(COMMON_PORT) -I$(GEN_DIR)/mavlink \
                  --suppress='*:$(GEN_DIR)/mavlink/*' -j4 -D__GNUC__ -D__ARM_ARCH_7EM__
# The host executable once more as on Linux, so its SocketCAN part is analysed too.
cppcheck:
	$(CPPCHECK) $(CPPCHECK_FLAGS) $(CORE_SRCS) $(GEN_SRCS) $(COMMON_SRCS) $(wildcard $(HOST_PORT)/*.c) $(STM32_SRCS)
	$(CPPCHECK) $(CPPCHECK_FLAGS) -D__linux__ $(HOST_NODE_SRCS)

# ---------------------------------------------------------------- fuzzing (libFuzzer; not part of `all`)
# tests/fuzz/fuzz_slcan.c (SLCAN bytes -> mrs_slcan -> mrs_node -> mrs_slcan_encode), fuzz_node.c (raw
# frame records -> mrs_node) and fuzz_mavlink.c (USART bytes -> mrs_mavlink, polled; seeds from
# tests/fuzz/make_mavlink_corpus.py), linked with core + gen + port/common built the same way. -fno-sanitize-recover:
# a UBSan finding stops the run like an ASan one. The warning set applies to everything but gen/, whose cantools
# output passes floats to its double helpers (clang's -Wdouble-promotion flags the argument, gcc's does not;
# gen is held to the set by the gcc builds). Each fuzzer runs FUZZ_SECONDS on a copy of
# tests/fuzz/corpus/NAME in $(BUILD)/fuzz/corpus/NAME (libFuzzer adds its new inputs there, never to the
# repository); a crash, a leak, a hang over 5 s or 1 GB of RSS fails the target, with the input saved as
# $(BUILD)/fuzz/fuzz_NAME-crash-* (reproduce: $(BUILD)/fuzz/fuzz_NAME FILE). `make -j3 fuzz` runs them at once.
FUZZ_CC ?= clang
FUZZ_SECONDS ?= 20
FUZZ_DIR := $(TEST_DIR)/fuzz
FUZZ_BASE := $(CSTD) -g -O1 -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=all -ffp-contract=off $(INC)
FUZZ_CFLAGS := $(FUZZ_BASE) $(WARN)
FUZZ_OBJ := $(BUILD)/fuzz/obj
FUZZ_LIB_OBJS := $(patsubst $(CORE_DIR)/%.c,$(FUZZ_OBJ)/core/%.o,$(CORE_SRCS)) \
                 $(patsubst $(GEN_DIR)/%.c,$(FUZZ_OBJ)/gen/%.o,$(GEN_SRCS)) \
                 $(patsubst $(COMMON_PORT)/%.c,$(FUZZ_OBJ)/common/%.o,$(COMMON_SRCS))
FUZZ_NAMES := slcan node mavlink
FUZZ_BINS := $(patsubst %,$(BUILD)/fuzz/fuzz_%,$(FUZZ_NAMES))
FUZZ_RUN_FLAGS := -max_total_time=$(FUZZ_SECONDS) -timeout=5 -rss_limit_mb=1024 -print_final_stats=1
FUZZ_DICT_slcan := -dict=$(FUZZ_DIR)/slcan.dict
FUZZ_DICT_mavlink := -dict=$(FUZZ_DIR)/mavlink.dict
FUZZ_RUNS := $(patsubst %,fuzz-run-%,$(FUZZ_NAMES))

.PHONY: fuzz fuzz-build $(FUZZ_RUNS)
fuzz: $(FUZZ_RUNS)

fuzz-build: $(FUZZ_BINS)

# static pattern rules: make looks for no implicit rule of a phony target
$(FUZZ_RUNS): fuzz-run-%: $(BUILD)/fuzz/fuzz_%
	@rm -rf $(BUILD)/fuzz/corpus/$*
	@mkdir -p $(BUILD)/fuzz/corpus/$*
	cp $(FUZZ_DIR)/corpus/$*/* $(BUILD)/fuzz/corpus/$*/
	ASAN_OPTIONS=detect_leaks=1 UBSAN_OPTIONS=print_stacktrace=1 $< $(FUZZ_RUN_FLAGS) $(FUZZ_DICT_$*) \
	  -artifact_prefix=$(BUILD)/fuzz/fuzz_$*- $(BUILD)/fuzz/corpus/$*

$(FUZZ_BINS): $(BUILD)/fuzz/fuzz_%: $(FUZZ_DIR)/fuzz_%.c $(FUZZ_LIB_OBJS)
	@mkdir -p $(@D)
	$(FUZZ_CC) $(FUZZ_CFLAGS) $(DEPFLAGS) -o $@ $< $(FUZZ_LIB_OBJS) -lm

$(FUZZ_OBJ)/core/%.o: $(CORE_DIR)/%.c
	@mkdir -p $(@D)
	$(FUZZ_CC) $(FUZZ_CFLAGS) $(DEPFLAGS) -c $< -o $@
$(FUZZ_OBJ)/gen/%.o: $(GEN_DIR)/%.c
	@mkdir -p $(@D)
	$(FUZZ_CC) $(FUZZ_BASE) $(DEPFLAGS) -c $< -o $@
$(FUZZ_OBJ)/common/%.o: $(COMMON_PORT)/%.c
	@mkdir -p $(@D)
	$(FUZZ_CC) $(FUZZ_CFLAGS) $(DEPFLAGS) -c $< -o $@

clean:
	rm -rf $(BUILD)

-include $(shell find $(BUILD) -name '*.d' 2>/dev/null)

# `make -s print-HOST_CFLAGS`: the value of a variable (bench/bench_step.py compiles its driver with the
# host flags).
print-%:
	@echo '$($*)'
