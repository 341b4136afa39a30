# STM32F4 images (NUCLEO-F446RE; emulation on QEMU's netduinoplus2 = STM32F405) from the
# single-precision generated code, into build/stm32f4/:
#
#   lfjc_stm32f4.elf / .bin        board: encoders on TIM2/TIM5, output on the DAC (PA4)
#   lfjc_stm32f4_pwm.elf / .bin    board: output as PWM + direction to an H-bridge (PB6/PB7)
#   lfjc_stm32f4_gains.elf / .bin  board, DAC, runtime gains (lfjc_<ctrl>_step_p, 'gain' command)
#   lfjc_stm32f4_emu.elf           QEMU: encoders and output as frames to the virtual cart
#   lfjc_stm32f4_emu_gains.elf     QEMU, runtime gains
#   lfjc_stm32f4_emu_nobrake.elf   QEMU, braking zone and RMS limit off (tests: the position limit)
#   lfjc_stm32f4_emu_rms.elf       QEMU, RMS limit over a 0.5 s window (tests: the RMS limit)
#
#   make -C firmware_harness/stm32f4 [BUILD=dir] [GEN=generated_c/single] [IMAGES=...]
#   make -C firmware_harness/stm32f4 size
#
# The generated files are compiled as they are, with the flags their manifest records
# (lfjc flash and the tests pass them in from generated_c/manifest.json).

HERE  := $(patsubst %/,%,$(dir $(abspath $(lastword $(MAKEFILE_LIST)))))
ROOT  := $(abspath $(HERE)/../..)
SRC   := $(ROOT)/firmware_harness/src
GEN   ?= $(ROOT)/generated_c/single
BUILD ?= $(ROOT)/build/stm32f4

CROSS   ?= arm-none-eabi-
CC      := $(CROSS)gcc
OBJCOPY := $(CROSS)objcopy
SIZE    := $(CROSS)size

ARCH := -mcpu=cortex-m4 -mthumb -mfpu=fpv4-sp-d16 -mfloat-abi=hard
# -ffp-contract=off: no fused multiply-adds, each operation rounds as on the host.
# -fno-math-errno: sqrtf is the FPU instruction; nothing reads errno in the loop.
OPT  := -O2 -ffunction-sections -fdata-sections -ffp-contract=off -fno-math-errno
HAND_FLAGS       := -std=c99 -pedantic -Wall -Wextra -Werror
# The shared supervisor (src/supervisor.h) checks in float: the FPU is single precision, and
# its decisions are those of the host harness's double ones (see supervisor.c).
BOARD_DEFS       := -DLFJC_SUP_SINGLE
GEN_CASADI       ?= -std=c99 -Wall -Wextra -Wno-unused-parameter -Werror
GEN_WRAPPERS     ?= -std=c99 -pedantic -Wall -Wextra -Werror
GEN_SINGLE_EXTRA ?= -Wdouble-promotion -Wfloat-conversion
LDFLAGS := $(ARCH) -nostartfiles -T $(HERE)/stm32f4.ld -Wl,--gc-sections
LDLIBS  := -lm -lc -lgcc
INC     := -I$(HERE) -I$(SRC) -I$(GEN)

IMAGES ?= lfjc_stm32f4 lfjc_stm32f4_pwm lfjc_stm32f4_gains lfjc_stm32f4_emu lfjc_stm32f4_emu_gains \
          lfjc_stm32f4_emu_nobrake lfjc_stm32f4_emu_rms
defs_lfjc_stm32f4       :=
defs_lfjc_stm32f4_pwm   := -DLFJC_OUTPUT_PWM
defs_lfjc_stm32f4_gains := -DLFJC_RUNTIME_GAINS
defs_lfjc_stm32f4_emu   := -DLFJC_IO_EMU -DLFJC_TEST_COMMANDS
defs_lfjc_stm32f4_emu_gains := -DLFJC_IO_EMU -DLFJC_TEST_COMMANDS -DLFJC_RUNTIME_GAINS
defs_lfjc_stm32f4_emu_nobrake := -DLFJC_IO_EMU -DLFJC_TEST_COMMANDS -DLFJC_SUP_BRAKING_ZONE=0 -DLFJC_SUP_RMS_LIMIT_V=0.0f
defs_lfjc_stm32f4_emu_rms := -DLFJC_IO_EMU -DLFJC_TEST_COMMANDS -DLFJC_SUP_RMS_WINDOW_S=0.5f
io_lfjc_stm32f4         := io_board
io_lfjc_stm32f4_pwm     := io_board
io_lfjc_stm32f4_gains   := io_board
io_lfjc_stm32f4_emu     := io_emu
io_lfjc_stm32f4_emu_gains := io_emu
io_lfjc_stm32f4_emu_nobrake := io_emu
io_lfjc_stm32f4_emu_rms := io_emu

BUILD_KEY := $(GEN) | $(GEN_CASADI) | $(GEN_WRAPPERS) | $(GEN_SINGLE_EXTRA) | $(ARCH) $(OPT) $(HAND_FLAGS) $(BOARD_DEFS)
STAMP := $(BUILD)/build-key.txt
$(shell mkdir -p '$(BUILD)/gen' && (echo '$(BUILD_KEY)' | cmp -s - '$(STAMP)' || echo '$(BUILD_KEY)' > '$(STAMP)'))

# The laws of the generated lfjc_laws.h (the X(name, NAME) lines of LFJC_LAWS, which
# src/controller_list.h makes the list src/controllers.c and fw.c expand): their sources.
CONTROLLERS := $(shell sed -n 's/^[[:space:]]*X(\([a-z0-9_]*\),[[:space:]]*[A-Z0-9_]*)[[:space:]\\]*$$/\1/p' '$(GEN)/lfjc_laws.h')
ifeq ($(strip $(CONTROLLERS)),)
$(error $(GEN)/lfjc_laws.h lists no controller (run lfjc codegen))
endif
GEN_WRAPPER_SRCS := $(foreach c,$(CONTROLLERS),lfjc_$(c)) lfjc_vfilter lfjc_reference lfjc_plant
GEN_CASADI_SRCS  := $(foreach c,$(CONTROLLERS),lfjc_$(c)_casadi lfjc_$(c)_p_casadi) lfjc_vfilter_casadi lfjc_reference_casadi lfjc_plant_casadi
GEN_OBJS  := $(foreach f,$(GEN_WRAPPER_SRCS) $(GEN_CASADI_SRCS),$(BUILD)/gen/$(f).o)
SHARED_OBJS := $(BUILD)/supervisor.o $(BUILD)/sample.o $(BUILD)/refsig.o $(BUILD)/controllers.o $(BUILD)/startup.o \
               $(BUILD)/link_parse.o

.PHONY: all size clean
all: $(foreach i,$(IMAGES),$(BUILD)/$(i).elf $(BUILD)/$(i).bin)

$(foreach f,$(GEN_WRAPPER_SRCS),$(eval $(BUILD)/gen/$(f).o: $(GEN)/$(f).c $(STAMP) ; \
	$$(CC) $$(ARCH) $$(OPT) $$(GEN_WRAPPERS) $$(GEN_SINGLE_EXTRA) -I$$(GEN) -MMD -MP -c $$< -o $$@))
$(foreach f,$(GEN_CASADI_SRCS),$(eval $(BUILD)/gen/$(f).o: $(GEN)/$(f).c $(STAMP) ; \
	$$(CC) $$(ARCH) $$(OPT) $$(GEN_CASADI) $$(GEN_SINGLE_EXTRA) -I$$(GEN) -MMD -MP -c $$< -o $$@))

$(BUILD)/%.o: $(SRC)/%.c $(STAMP)
	$(CC) $(ARCH) $(OPT) $(HAND_FLAGS) $(BOARD_DEFS) $(INC) -MMD -MP -c $< -o $@
$(BUILD)/%.o: $(HERE)/%.c $(STAMP)
	$(CC) $(ARCH) $(OPT) $(HAND_FLAGS) $(BOARD_DEFS) $(INC) -MMD -MP -c $< -o $@

# $(1) = image name
define image_rules
$(BUILD)/$(1)_fw.o: $(HERE)/fw.c $(STAMP)
	$$(CC) $$(ARCH) $$(OPT) $$(HAND_FLAGS) $$(BOARD_DEFS) $$(INC) $(defs_$(1)) -MMD -MP -c $$< -o $$@
$(BUILD)/$(1)_io.o: $(HERE)/$(io_$(1)).c $(STAMP)
	$$(CC) $$(ARCH) $$(OPT) $$(HAND_FLAGS) $$(BOARD_DEFS) $$(INC) $(defs_$(1)) -MMD -MP -c $$< -o $$@
$(BUILD)/$(1).elf: $(BUILD)/$(1)_fw.o $(BUILD)/$(1)_io.o $(SHARED_OBJS) $(GEN_OBJS) $(HERE)/stm32f4.ld
	$$(CC) $$(LDFLAGS) -Wl,-Map=$$(@:.elf=.map) -o $$@.tmp $$(filter %.o,$$^) $$(LDLIBS)
	mv $$@.tmp $$@
endef
$(foreach i,$(IMAGES),$(eval $(call image_rules,$(i))))

$(BUILD)/%.bin: $(BUILD)/%.elf
	$(OBJCOPY) -O binary $< $@.tmp
	mv $@.tmp $@

size: all
	$(SIZE) $(foreach i,$(IMAGES),$(BUILD)/$(i).elf)

clean:
	rm -rf $(BUILD)

-include $(wildcard $(BUILD)/*.d $(BUILD)/gen/*.d)
