# Build the dsPIC30F2012 firmware with Microchip XC16 (not in this workspace's environment,
# so this Makefile has not been run; see ../README.md).
#   make XC16=/opt/microchip/xc16/v2.10            -> build/underact_board.hex
#   make XC16=... BAUD=460800                      the line rate (115200 default; 460800 for 2048 Hz)
#   make flash                                     MPLAB IPE's command line, PICkit 4
XC16 ?= /opt/microchip/xc16/v2.10
MCU := 30F2012
BAUD ?= 115200
CC := $(XC16)/bin/xc16-gcc
BIN2HEX := $(XC16)/bin/xc16-bin2hex
IPECMD ?= /opt/microchip/mplabx/v6.20/mplab_platform/mplab_ipe/ipecmd.sh
TOOL ?= PPK4
OUT := build
SRCS := main.c clock_math.c ../core/board.c ../core/host_rx.c ../core/crc16.c ../core/compact_rx.c ../core/crc8.c
# -Werror is left to the host build (firmware/Makefile): these sources have not met XC16 yet.
CFLAGS := -mcpu=$(MCU) -std=gnu99 -O1 -Wall -Wextra -DLINE_BAUD=$(BAUD)UL
LDFLAGS := -mcpu=$(MCU) -Wl,--script=p$(MCU).gld,--heap=0,--stack=128,-Map=$(OUT)/underact_board.map,--report-mem

.PHONY: all flash clean

all: $(OUT)/underact_board.hex

$(OUT)/underact_board.elf: $(SRCS) $(wildcard *.h ../core/*.h) Makefile
	@mkdir -p $(OUT)
	$(CC) $(CFLAGS) $(LDFLAGS) -o $@ $(SRCS)

$(OUT)/underact_board.hex: $(OUT)/underact_board.elf
	$(BIN2HEX) $<

flash: $(OUT)/underact_board.hex
	$(IPECMD) -T$(TOOL) -P$(MCU) -M -F$< -OL

clean:
	rm -rf $(OUT)
