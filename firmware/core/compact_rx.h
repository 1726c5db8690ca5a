/* The board's receiver of the compact DRIVE frames (5 bytes, no sync byte),
 * compact.py's CompactParser in C: locked, the next 5 bytes must pass the CRC-8, carry the
 * marker and the next SEQ; hunting, a window that passes is taken only with the 5 bytes
 * after it passing too with the next SEQ; anchored (compact_rx_anchor: a frame boundary is
 * known, as after a 9-byte frame), the window there is taken alone if it passes with the
 * SEQ given.  At most 2 frames and 11 windows per byte. */
#ifndef UNDERACT_COMPACT_RX_H
#define UNDERACT_COMPACT_RX_H
#include <stdint.h>
#include "host_rx.h"

#define COMPACT_FRAME_BYTES 5u
#define COMPACT_DRIVE_MARKER 0x0Au    /* bits 1-3 of byte 0 */

typedef struct {
    uint8_t buf[2u * COMPACT_FRAME_BYTES];
    uint8_t len;
    uint8_t locked;
    uint8_t last_seq;
    uint8_t anchored;             /* the next window begins at a known frame boundary */
    uint8_t anchor_seq;           /* ... and must carry this SEQ */
    uint32_t frames;
    uint32_t crc_errors;          /* windows that failed while locked */
    uint32_t garbage_bytes;       /* bytes skipped while hunting */
} compact_rx_t;

void compact_rx_init(compact_rx_t *rx);
/* The next byte pushed begins a frame, taken alone if it passes and carries seq (mod 16). */
void compact_rx_anchor(compact_rx_t *rx, uint8_t seq);
/* A compact DRIVE as the host frame of the same meaning; 0 if its CRC or marker fails. */
uint8_t compact_decode_drive(const uint8_t *b, host_frame_t *out);
/* Feed one byte; returns how many frames (0..2) it completed, in out[0..]. */
uint8_t compact_rx_push(compact_rx_t *rx, uint8_t byte, host_frame_t out[2]);
/* A compact board frame: SEQ (low 4 bits) | flags, 12-bit counters, CRC-8. */
void compact_encode_board(uint8_t seq, uint16_t r1, uint16_t r2, uint8_t flags, uint8_t *out);

#endif
