/* Wire constants of PROTOCOL.md (src/underact_board_driver/PROTOCOL.md).
 * protocol.py holds the same numbers for the host; the differential tests check both
 * ends agree byte for byte. */
#ifndef UNDERACT_PROTOCOL_DEFS_H
#define UNDERACT_PROTOCOL_DEFS_H

#define HOST_SYNC 0x5Au
#define BOARD_SYNC 0xA5u
#define HOST_FRAME_BYTES 9u
#define BOARD_FRAME_BYTES 10u

/* Commands: high nibble of the CMD byte. */
#define CMD_DRIVE 0x1u
#define CMD_ZERO 0x2u
#define CMD_CONFIGURE 0x3u
/* DRIVE flag: low nibble of the CMD byte. */
#define DRIVE_ENABLE 0x1u

/* Duty in 1/2047 of the supply, -2047..2047. */
#define DUTY_FULL_SCALE 2047

/* Status flags, bits 12..15 of the board frame's DS word (given here as 0..3). */
#define FLAG_ENABLED 0x1u
#define FLAG_WATCHDOG 0x2u
#define FLAG_FAULT 0x4u
#define FLAG_ZEROED 0x8u

/* Power-up watchdog time. */
#define DEFAULT_WATCHDOG_MS 100u

#endif
