# Processor-in-the-loop images for the mps2-an386 (Cortex-M4F) under qemu-system-arm:
# one ELF per controller and precision, build/mcu/pil_<controller>_<double|single>.elf.
#
#   make -C firmware_harness/mcu            # all eight images (lfjc pil runs this itself)
#   make -C firmware_harness/mcu BUILD=/tmp/mcu GEN=/path/to/generated_c
#
# The generated files are compiled as they are, with the flags their manifest records
# (lfjc pil passes them in from generated_c/manifest.json; the defaults below are the same).

MCU_DIR := $(patsubst %/,%,$(dir $(abspath $(lastword $(MAKEFILE_LIST)))))
ROOT    := $(abspath $(MCU_DIR)/../..)
GEN     ?= $(ROOT)/generated_c
BUILD   ?= $(ROOT)/build/mcu
# The generated laws (the X(name, NAME) lines of lfjc_laws.h), unless given.
CONTROLLERS ?= $(shell sed -n 's/^[[:space:]]*X(\([a-z0-9_]*\),[[:space:]]*[A-Z0-9_]*)[[:space:]\\]*$$/\1/p' '$(GEN)/lfjc_laws.h')

CROSS ?= arm-none-eabi-
CC    := $(CROSS)gcc
SIZE  := $(CROSS)size

ARCH := -mcpu=cortex-m4 -mthumb -mfpu=fpv4-sp-d16 -mfloat-abi=hard
# -ffp-contract=off: no fused multiply-adds, so each operation rounds as on the host.
# -fno-math-errno: sqrtf becomes the FPU instruction; nothing reads errno in the loop.
OPT  := -O2 -ffunction-sections -fdata-sections -ffp-contract=off -fno-math-errno
HAND_FLAGS    := -std=c99 -pedantic -Wall -Wextra -Werror -Wdouble-promotion
GEN_CASADI    ?= -std=c99 -Wall -Wextra -Wno-unused-parameter -Werror
GEN_WRAPPERS  ?= -std=c99 -pedantic -Wall -Wextra -Werror
GEN_SINGLE_EXTRA ?= -Wdouble-promotion -Wfloat-conversion
LDFLAGS := $(ARCH) -nostartfiles -T $(MCU_DIR)/mps2_an386.ld -Wl,--gc-sections
LDLIBS  := -lm -lc -lgcc

PRECISIONS := double single
gen_dir_double := $(GEN)
gen_dir_single := $(GEN)/single
extra_double :=
extra_single := $(GEN_SINGLE_EXTRA)

# Objects depend on what they were built from (generated tree, flags): switching GEN or a
# flag for the same BUILD rebuilds, even where file times alone would not say so.
BUILD_KEY := $(GEN) | $(GEN_CASADI) | $(GEN_WRAPPERS) | $(GEN_SINGLE_EXTRA) | $(ARCH) $(OPT) $(HAND_FLAGS)
STAMP := $(BUILD)/build-key.txt
$(shell mkdir -p '$(BUILD)' && (echo '$(BUILD_KEY)' | cmp -s - '$(STAMP)' || echo '$(BUILD_KEY)' > '$(STAMP)'))

IMAGES := $(foreach p,$(PRECISIONS),$(foreach c,$(CONTROLLERS),$(BUILD)/pil_$(c)_$(p).elf))

.PHONY: all clean
all: $(IMAGES)

HAND_OBJS := $(BUILD)/startup.o $(BUILD)/semihost.o
$(BUILD)/%.o: $(MCU_DIR)/%.c $(STAMP) | $(BUILD)
	$(CC) $(ARCH) $(OPT) $(HAND_FLAGS) -MMD -MP -c $< -o $@

# $(1) = precision, $(2) = controller
define image_rules
$(BUILD)/$(1)/lfjc_$(2).o: $(gen_dir_$(1))/lfjc_$(2).c $(STAMP) | $(BUILD)/$(1)
	$$(CC) $$(ARCH) $$(OPT) $$(GEN_WRAPPERS) $(extra_$(1)) -I$(gen_dir_$(1)) -MMD -MP -c $$< -o $$@
$(BUILD)/$(1)/lfjc_$(2)_casadi.o: $(gen_dir_$(1))/lfjc_$(2)_casadi.c $(STAMP) | $(BUILD)/$(1)
	$$(CC) $$(ARCH) $$(OPT) $$(GEN_CASADI) $(extra_$(1)) -I$(gen_dir_$(1)) -MMD -MP -c $$< -o $$@
$(BUILD)/$(1)/pil_main_$(2).o: $(MCU_DIR)/pil_main.c $(STAMP) | $(BUILD)/$(1)
	$$(CC) $$(ARCH) $$(OPT) $$(HAND_FLAGS) -I$(gen_dir_$(1)) -I$(MCU_DIR) -DLFJC_CTRL=$(2) \
	    -DLFJC_CTRL_UPPER=$(shell echo $(2) | tr a-z A-Z) '-DLFJC_CTRL_HEADER="lfjc_$(2).h"' \
	    -MMD -MP -c $$< -o $$@
$(BUILD)/pil_$(2)_$(1).elf: $(HAND_OBJS) $(BUILD)/$(1)/pil_main_$(2).o $(BUILD)/$(1)/lfjc_$(2).o \
                            $(BUILD)/$(1)/lfjc_$(2)_casadi.o $(MCU_DIR)/mps2_an386.ld
	$$(CC) $$(LDFLAGS) -Wl,-Map=$$(@:.elf=.map) -o $$@.tmp $$(filter %.o,$$^) $$(LDLIBS)
	mv $$@.tmp $$@
endef
$(foreach p,$(PRECISIONS),$(foreach c,$(CONTROLLERS),$(eval $(call image_rules,$(p),$(c)))))

$(BUILD) $(BUILD)/double $(BUILD)/single:
	mkdir -p $@

clean:
	rm -rf $(BUILD)

-include $(wildcard $(BUILD)/*.d $(BUILD)/*/*.d)
