/* The board's receiver for host frames: the synchronisation state machine of
 * PROTOCOL.md ("Receiving"), one byte per call.
 *
 * 1. discard bytes until a SYNC byte (counted as garbage);
 * 2. buffer a whole frame length from that SYNC byte;
 * 3. CRC good: the frame is complete, the buffer empties;
 * 4. CRC bad: count it, drop only the SYNC byte and hunt again in the buffered bytes.
 *
 * Worst case per byte: one CRC over 9 bytes and one shift of at most 8 bytes. */
#ifndef UNDERACT_HOST_RX_H
#define UNDERACT_HOST_RX_H
#include <stdint.h>
#include "protocol_defs.h"

typedef struct {
    uint8_t seq;
    uint8_t command;   /* high nibble of CMD */
    uint8_t flags;     /* low nibble of CMD */
    uint16_t arg0;     /* raw 16-bit fields */
    uint16_t arg1;
} host_frame_t;

typedef struct {
    uint8_t buf[HOST_FRAME_BYTES];
    uint8_t len;               /* bytes buffered from a SYNC byte */
    uint32_t frames;           /* good frames completed */
    uint32_t crc_errors;       /* candidates whose CRC failed */
    uint32_t garbage_bytes;    /* bytes skipped while hunting for SYNC */
} host_rx_t;

void host_rx_init(host_rx_t *rx);
/* Forget buffered bytes; the counters stay. */
void host_rx_reset(host_rx_t *rx);
/* Feed one received byte; returns 1 and fills *out when it completes a good frame. */
uint8_t host_rx_push(host_rx_t *rx, uint8_t byte, host_frame_t *out);

#endif
