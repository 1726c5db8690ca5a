#include "compact_rx.h"
#include "crc8.h"

void compact_rx_init(compact_rx_t *rx)
{
    uint8_t i;
    for (i = 0; i < 2u * COMPACT_FRAME_BYTES; i++)
        rx->buf[i] = 0;
    rx->len = 0;
    rx->locked = 0;
    rx->last_seq = 0;
    rx->anchored = 0;
    rx->anchor_seq = 0;
    rx->frames = 0;
    rx->crc_errors = 0;
    rx->garbage_bytes = 0;
}

void compact_rx_anchor(compact_rx_t *rx, uint8_t seq)
{
    rx->len = 0;
    rx->locked = 0;
    rx->anchored = 1;
    rx->anchor_seq = (uint8_t)(seq & 0x0Fu);
}

static uint16_t sign_extend12(uint16_t v)
{
    return (uint16_t)((v & 0x800u) ? (v | 0xF000u) : v);
}

uint8_t compact_decode_drive(const uint8_t *b, host_frame_t *out)
{
    uint16_t d1, d2;
    if ((b[0] & 0x0Eu) != COMPACT_DRIVE_MARKER || crc8(b, 4, COMPACT_HOST_CRC_INIT) != b[4])
        return 0;
    d1 = (uint16_t)(b[1] | ((uint16_t)(b[2] & 0x0Fu) << 8));
    d2 = (uint16_t)((b[2] >> 4) | ((uint16_t)b[3] << 4));
    out->seq = (uint8_t)(b[0] >> 4);
    out->command = CMD_DRIVE;
    out->flags = (uint8_t)(b[0] & 0x01u);
    out->arg0 = sign_extend12(d1);
    out->arg1 = sign_extend12(d2);
    return 1;
}

static void drop(compact_rx_t *rx, uint8_t n)
{
    uint8_t i;
    if (n >= rx->len) {
        rx->len = 0;
        return;
    }
    for (i = 0; (uint8_t)(i + n) < rx->len && (uint8_t)(i + n) < 2u * COMPACT_FRAME_BYTES; i++)
        rx->buf[i] = rx->buf[i + n];
    rx->len = (uint8_t)(rx->len - n);
}

/* A frame at the front of the buffer is taken: returned (at most 2 per byte), and the receiver locks on it. */
static void take(compact_rx_t *rx, const host_frame_t *f, host_frame_t out[2], uint8_t *n)
{
    if (*n < 2u)
        out[(*n)++] = *f;
    rx->frames++;
    rx->locked = 1;
    rx->last_seq = f->seq;
    drop(rx, COMPACT_FRAME_BYTES);
}

uint8_t compact_rx_push(compact_rx_t *rx, uint8_t byte, host_frame_t out[2])
{
    uint8_t n = 0;
    host_frame_t first, second;
    if (rx->len >= 2u * COMPACT_FRAME_BYTES)     /* cannot happen; keeps the index in bounds */
        drop(rx, 1);
    rx->buf[rx->len++] = byte;
    while (rx->len >= COMPACT_FRAME_BYTES) {      /* each pass drops a byte or returns */
        uint8_t ok = compact_decode_drive(rx->buf, &first);
        if (rx->anchored) {
            uint8_t expected = rx->anchor_seq;
            rx->anchored = 0;
            if (ok && first.seq == expected) {
                take(rx, &first, out, &n);
                continue;
            }
        }
        if (rx->locked) {
            if (!ok || first.seq != ((rx->last_seq + 1u) & 0x0Fu)) {
                rx->crc_errors++;
                rx->locked = 0;
                rx->garbage_bytes++;
                drop(rx, 1);
                continue;
            }
            take(rx, &first, out, &n);
            continue;
        }
        if (!ok) {
            rx->garbage_bytes++;
            drop(rx, 1);
            continue;
        }
        if (rx->len < 2u * COMPACT_FRAME_BYTES)
            break;
        if (compact_decode_drive(rx->buf + COMPACT_FRAME_BYTES, &second) &&
            second.seq == ((first.seq + 1u) & 0x0Fu) && n == 0u) {
            out[0] = first;
            out[1] = second;
            n = 2;
            rx->frames += 2;
            rx->locked = 1;
            rx->last_seq = second.seq;
            drop(rx, 2u * COMPACT_FRAME_BYTES);
            continue;
        }
        rx->garbage_bytes++;
        drop(rx, 1);
    }
    return n;
}

void compact_encode_board(uint8_t seq, uint16_t r1, uint16_t r2, uint8_t flags, uint8_t *out)
{
    out[0] = (uint8_t)(((seq & 0x0Fu) << 4) | (flags & 0x0Fu));
    out[1] = (uint8_t)(r1 & 0xFFu);
    out[2] = (uint8_t)(((r1 >> 8) & 0x0Fu) | ((r2 & 0x0Fu) << 4));
    out[3] = (uint8_t)((r2 >> 4) & 0xFFu);
    out[4] = crc8(out, 4, COMPACT_BOARD_CRC_INIT);
}
