# Host build of the portable firmware core (firmware/core) with gcc: the shared library the
# differential tests and `board_emulator --firmware c` load, built warning-free under
# -Wall -Wextra -Werror -pedantic and gcc's static analyser (-fanalyzer).
#   make -C firmware           the library, build/libboardcore.so
#   make -C firmware analyze   the same sources under gcc -fanalyzer (warnings are errors)
#   make -C firmware clean
# The dsPIC build is firmware/dspic30f/Makefile (Microchip XC16, not installable here).
CC = gcc
CORE := core
OUT := build
# The core, plus the HAL's register-free arithmetic (clock, baud, PWM) so that it is tested too.
SRCS := $(CORE)/crc16.c $(CORE)/crc8.c $(CORE)/host_rx.c $(CORE)/compact_rx.c $(CORE)/board.c dspic30f/clock_math.c
HDRS := $(wildcard $(CORE)/*.h) dspic30f/clock_math.h
WARN := -std=c99 -pedantic -Wall -Wextra -Werror -Wshadow -Wconversion -Wsign-conversion \
        -Wstrict-prototypes -Wmissing-prototypes -Wcast-align -Wundef
CFLAGS ?= -O2
LIB := $(OUT)/libboardcore.so

.PHONY: all lib analyze hal-check clean
SHELL := /bin/bash

all: lib analyze hal-check

lib: $(LIB)

$(LIB): $(SRCS) $(HDRS) Makefile
	@mkdir -p $(OUT)
	$(CC) $(WARN) $(CFLAGS) -fPIC -shared -o $@.tmp $(SRCS)
	mv $@.tmp $@

analyze: $(OUT)/.analyzed

# One object per source under the analyser; any finding fails the build (-Werror).
$(OUT)/.analyzed: $(SRCS) $(HDRS) Makefile
	@mkdir -p $(OUT)/analyzer
	for s in $(SRCS); do \
	  $(CC) $(WARN) -O0 -fanalyzer -c $$s -o $(OUT)/analyzer/$$(basename $$s .c).o || exit 1; \
	done
	touch $@

# The HAL (dspic30f/main.c) checked as C by gcc against a stub of the SFRs
# (dspic30f/host_stub/xc.h): types and conversions only, not the real register names,
# which only XC16 can check.  The stub's configuration-word macros are not C99.
hal-check: $(OUT)/.hal-checked

$(OUT)/.hal-checked: dspic30f/main.c dspic30f/board_pins.h dspic30f/host_stub/xc.h $(HDRS) Makefile
	@mkdir -p $(OUT)
	$(CC) $(filter-out -pedantic,$(WARN)) -std=gnu99 -Wno-missing-prototypes -Idspic30f/host_stub -fsyntax-only dspic30f/main.c
	touch $@

clean:
	rm -rf $(OUT)
