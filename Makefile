# rig: the one build and set-up story. `make accept` and `make test` install what is missing
# (Debian packages, the .venv/ with pinned Python packages), build what they need, then run.

PYTHON_SYSTEM ?= python3
VENV      := .venv
PY        := $(VENV)/bin/python
BUILD     := build
DEB_PACKAGES := gcc-avr avr-libc binutils-avr simavr libsimavr-dev libelf-dev avrdude \
                arduino-core-avr ser2net pkg-config gcc make python3-venv
SUDO      := $(shell [ "$$(id -u)" = 0 ] || echo sudo)

# Generated MAVLink code: C headers for the firmware and a Python module for the host.
MAVGEN_DIR := $(BUILD)/mavlink
DIALECT_H  := $(MAVGEN_DIR)/c/rig/mavlink.h
DIALECT_PY := $(MAVGEN_DIR)/python/rig_dialect.py

# Firmware image (contract: build/firmware/ins.elf and build/firmware/ins.hex).
FW_SRC    := $(strip $(wildcard firmware/*.c) $(wildcard firmware/core/*.c))
FW_HDR    := $(wildcard firmware/*.h) $(wildcard firmware/core/*.h)
AVR_CC    := avr-gcc
AVR_FLAGS := -mmcu=atmega328p -DF_CPU=16000000UL -Os -std=gnu11 -Wall -Wextra -Werror \
             -ffunction-sections -fdata-sections -fno-fat-lto-objects -flto \
             -I$(MAVGEN_DIR)/c -Ifirmware -Ifirmware/core
# The flash below the Uno's bootloader (Optiboot has the top 512 B) and the static RAM budget
# (1,536 of the 2,048 B, the rest for the stack): an image past either is a link error (the
# linker's own ATmega328P regions are 128 KB and 64 KB).
AVR_LDFLAGS := -Wl,--gc-sections -lm -Wl,--defsym=__TEXT_REGION_LENGTH__=32256 \
               -Wl,--defsym=__DATA_REGION_LENGTH__=1536

# Emulator harness (C, against Debian's libsimavr 1.6), sources next to rig.sim.
HARNESS_SRC := $(wildcard rig/sim/harness/*.c)
HARNESS_HDR := $(wildcard rig/sim/harness/*.h)
HARNESS     := $(BUILD)/sim/rig-harness

# Small test firmwares for the harness: one ELF per firmware/testfw/*.c.
TESTFW_SRC := $(wildcard firmware/testfw/*.c)
TESTFW_ELF := $(patsubst firmware/testfw/%.c,$(BUILD)/testfw/%.elf,$(TESTFW_SRC))

# The Uno's bootloader, Optiboot 4.4, built from the source Debian's arduino-core-avr ships with
# the flags of its Makefile for the Uno. The HEX beside that source was built by Debian's
# avr-gcc 5.4 into 532 B: past the 512 B boot section, its last bytes beyond the end of flash
# and its version word over its own code, so no Uno could run it. Two more optimisation flags
# bring gcc 5.4 back to 500 B; the recipe refuses an image that overruns the version word.
OPTIBOOT_SRC := /usr/share/arduino/hardware/arduino/avr/bootloaders/optiboot
OPTIBOOT     := $(BUILD)/optiboot/optiboot_atmega328.hex

# Host build of the portable estimation core, loaded by the unit tests through ctypes.
CORE_SRC := $(wildcard firmware/core/*.c)
CORE_LIB := $(BUILD)/host/libinscore.so

.PHONY: setup system-deps python-deps build firmware harness optiboot testfw core examples accept test lint benchmarks bench-uno clean

accept: setup
	$(VENV)/bin/rig accept

# --dist loadgroup: the tests of one labgrid farm (tests/labgrid, xdist_group) share a worker
test: setup
	$(VENV)/bin/pytest -n 2 --dist loadgroup

# The bench suite on an emulated Uno through the path a real one takes (docs/uno-boot.md): a
# blank board (Optiboot only) on a pty, flashed with `rig flash` (avrdude), reset at each open.
UNO_LINK := $(BUILD)/uno-pty
bench-uno: setup
	@rm -f $(UNO_LINK)
	$(PY) -m rig sim serve --blank --pty $(UNO_LINK) > $(BUILD)/uno-serve.log 2>&1 & serve=$$!; \
	  trap 'kill $$serve; wait $$serve' EXIT; \
	  for i in $$(seq 120); do [ -L $(UNO_LINK) ] || ! kill -0 $$serve 2>/dev/null && break; \
	    sleep 1; done; \
	  [ -L $(UNO_LINK) ] || { cat $(BUILD)/uno-serve.log; exit 1; }; \
	  $(VENV)/bin/pytest -m hil tests/hil --rig=serial:$(UNO_LINK) --rig-flash $(PYTEST_ARGS)

setup: system-deps python-deps build

system-deps:
	@missing=$$(for p in $(DEB_PACKAGES); do dpkg-query -W -f='$${Status}\n' $$p 2>/dev/null \
	  | grep -q 'install ok installed' || echo $$p; done); \
	if [ -n "$$missing" ]; then \
	  echo "Installing Debian packages: $$missing"; \
	  $(SUDO) env DEBIAN_FRONTEND=noninteractive apt-get update -q && \
	  $(SUDO) env DEBIAN_FRONTEND=noninteractive apt-get install -y -q $$missing; \
	fi

python-deps: $(VENV)/.installed

$(VENV)/.installed: requirements.txt requirements-dev.txt pyproject.toml
	[ -x $(PY) ] || $(PYTHON_SYSTEM) -m venv $(VENV)
	$(PY) -m pip install -q --disable-pip-version-check -r requirements-dev.txt
	$(PY) -m pip install -q --disable-pip-version-check --no-deps -e .
	touch $@

# Parts whose sources do not exist yet are skipped, so a partial tree still builds.
build: $(DIALECT_PY) $(if $(FW_SRC),firmware) $(if $(HARNESS_SRC),harness) $(if $(TESTFW_SRC),testfw) \
       $(if $(CORE_SRC),core) $(if $(wildcard $(OPTIBOOT_SRC)/optiboot.c),optiboot) examples

$(DIALECT_H) $(DIALECT_PY) &: firmware/rig.xml $(VENV)/.installed
	rm -rf $(MAVGEN_DIR) && mkdir -p $(MAVGEN_DIR)/xml $(MAVGEN_DIR)/c $(MAVGEN_DIR)/python
	cp "$$($(PY) -c 'import pymavlink,os;print(os.path.dirname(pymavlink.__file__))')/dialects/v20/minimal.xml" \
	   firmware/rig.xml $(MAVGEN_DIR)/xml/
	$(PY) -m pymavlink.tools.mavgen --lang=C --wire-protocol=2.0 \
	   --output=$(MAVGEN_DIR)/c $(MAVGEN_DIR)/xml/rig.xml > /dev/null
	$(PY) -m pymavlink.tools.mavgen --lang=Python3 --wire-protocol=2.0 \
	   --output=$(DIALECT_PY) $(MAVGEN_DIR)/xml/rig.xml > /dev/null

# Standard MAVLink (common.xml) C headers, for the MAVLink example sketch.
COMMON_H := $(MAVGEN_DIR)/common/c/common/mavlink.h
$(COMMON_H): $(VENV)/.installed
	rm -rf $(MAVGEN_DIR)/common && mkdir -p $(MAVGEN_DIR)/common/c
	$(PY) -m pymavlink.tools.mavgen --lang=C --wire-protocol=2.0 --output=$(MAVGEN_DIR)/common/c \
	   "$$($(PY) -c 'import pymavlink,os;print(os.path.dirname(pymavlink.__file__))')/dialects/v20/common.xml" > /dev/null

# Example firmware (examples/NAME/NAME.ino, Arduino sketches) as the Arduino builder makes
# them, with arduino-core-avr: build/examples/NAME.elf and .hex (rig/arduino.py).
EXAMPLES := $(patsubst examples/%/,%,$(filter-out examples/common/,$(wildcard examples/*/)))
EXAMPLE_ELF := $(patsubst %,$(BUILD)/examples/%.elf,$(EXAMPLES))
examples: $(EXAMPLE_ELF)

.SECONDEXPANSION:
$(BUILD)/examples/%.elf: $$(wildcard examples/$$*/*.ino) $(wildcard examples/common/*.h) rig/arduino.py $(COMMON_H)
	@mkdir -p $(@D)
	$(PY) -m rig.arduino examples/$* $(@D) -I examples/common -I $(MAVGEN_DIR)/common/c > /dev/null
	avr-size $@

firmware: $(BUILD)/firmware/ins.hex

# The build hash names the exact sources of this image; the host checks it against boot info.
# -mrelax lets the linker shorten calls and jumps within reach, -mcall-prologues shares the
# register save/restore code (together ~1 KB of flash for about 1 % more cycles).
# -mstrict-X -fno-move-loop-invariants: 238 B less flash for the same cycles (benchmarks.profile).
# --sort-section=name puts avr-libc's float routines (.text.avr-libc.fplib) among our functions
# instead of after all of them, so that more of the calls to them are in reach of rcall (82 B
# less flash at the time, where the order LTO gave had just cost 200); sample_restart, with most
# of those calls, is named to sort right after them (another 250 B). The thesis's float
# pipeline (INS_NO_SEED) stays out of the Uno's image: at ~40,000 cycles a sample it cannot run
# at 1 kHz and it does not fit beside ours; rig.analysis.replay runs it on the host build.
# ins.debug.elf: the same build with DWARF, for its types only (rig.sim.probes: struct members by
# name; the data addresses are checked against ins.elf's symbols). Not the image itself: with
# debug info -mrelax leaves an unreachable `ret` after each tail jump it shortens (18 B of flash
# that other code may need); avr-gcc 5's plain -g is stabs, so -gdwarf-4.
FW_BUILD = $(AVR_CC) $(AVR_FLAGS) -mrelax -mcall-prologues -mstrict-X -fno-move-loop-invariants \
	   -DINS_NO_SEED -DRIG_FW_HASH=$(FW_HASH)UL -DRIG_DIALECT_HASH=$(DIALECT_CRC)UL \
	   $(FW_SRC) $(AVR_LDFLAGS) -Wl,--sort-section=name
$(BUILD)/firmware/ins.elf: $(FW_SRC) $(FW_HDR) firmware/rig.xml $(DIALECT_H)
	@mkdir -p $(@D)
	$(eval FW_HASH := 0x$(shell cat $(FW_SRC) $(FW_HDR) firmware/rig.xml | sha256sum | cut -c1-8))
	$(eval DIALECT_CRC := $(shell $(PY) -c 'import zlib;print(hex(zlib.crc32(open("firmware/rig.xml","rb").read())))'))
	$(FW_BUILD) -o $@
	$(FW_BUILD) -gdwarf-4 -o $(BUILD)/firmware/ins.debug.elf
	echo $(FW_HASH) > $(BUILD)/firmware/ins.hash
	avr-size $@

$(BUILD)/firmware/ins.hex: $(BUILD)/firmware/ins.elf
	avr-objcopy -O ihex -R .eeprom $< $@

harness: $(HARNESS)

# The recipe is rig/sim/build.py's (an installed rig builds with it too): -Ifirmware there,
# the chip's registers, firmware/mpu6050_regs.h, are the firmware driver's.
$(HARNESS): $(HARNESS_SRC) $(HARNESS_HDR) firmware/mpu6050_regs.h rig/sim/build.py $(VENV)/.installed
	$(PY) -c 'from rig.sim.build import main; main()' $@

optiboot: $(OPTIBOOT)

$(OPTIBOOT): $(OPTIBOOT_SRC)/optiboot.c
	@mkdir -p $(@D)
	$(AVR_CC) -g -Wall -Os -fno-inline-small-functions -fno-split-wide-types -mrelax \
	   -fno-tree-scev-cprop -fno-move-loop-invariants -mmcu=atmega328p -DF_CPU=16000000L \
	   -DLED_START_FLASHES=3 -DBAUD_RATE=115200 -Wl,--section-start=.text=0x7e00 \
	   -Wl,--section-start=.version=0x7ffe -Wl,--relax -Wl,--gc-sections -nostartfiles \
	   -nostdlib $< -o $(@D)/optiboot_atmega328.elf
	@size=$$(avr-size -A $(@D)/optiboot_atmega328.elf | awk '$$1 == ".text" {print $$2}'); \
	  [ "$$size" -le 510 ] || { echo "Optiboot is $$size B, past its 510 B before the version word"; exit 1; }
	avr-objcopy -j .text -j .data -j .version --set-section-flags .version=alloc,load -O ihex \
	   $(@D)/optiboot_atmega328.elf $@

testfw: $(TESTFW_ELF)

# Every test firmware depends on all of them: some include another (mpu_poll.c is mpu_raw.c,
# mul.c the core's product routines), most testfw_io.h.
$(BUILD)/testfw/%.elf: firmware/testfw/%.c $(TESTFW_SRC) $(wildcard firmware/testfw/*.h) firmware/core/ins_mul.c firmware/core/ins_mul.h
	@mkdir -p $(@D)
	$(AVR_CC) -mmcu=atmega328p -DF_CPU=16000000UL -Os -std=gnu11 -Wall -Werror $< -o $@

core: $(CORE_LIB)

$(CORE_LIB): $(CORE_SRC) $(wildcard firmware/core/*.h)
	@mkdir -p $(@D)
	gcc -O2 -std=gnu11 -Wall -Wextra -Werror -ffp-contract=off -fPIC -shared -o $@ $(CORE_SRC) -lm

lint: $(VENV)/.installed
	$(VENV)/bin/ruff check rig tests benchmarks

benchmarks: setup
	$(PY) -m pip install -q --disable-pip-version-check -r benchmarks/requirements.txt
	$(PY) -m benchmarks

clean:
	rm -rf $(BUILD)
