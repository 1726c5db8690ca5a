#include "host_rx.h"
#include "crc16.h"

void host_rx_init(host_rx_t *rx)
{
    uint8_t i;
    for (i = 0; i < HOST_FRAME_BYTES; i++)
        rx->buf[i] = 0;
    rx->len = 0;
    rx->frames = 0;
    rx->crc_errors = 0;
    rx->garbage_bytes = 0;
}

void host_rx_reset(host_rx_t *rx)
{
    rx->len = 0;
}

static void decode(const uint8_t *b, host_frame_t *f)
{
    f->seq = b[1];
    f->command = (uint8_t)(b[2] >> 4);
    f->flags = (uint8_t)(b[2] & 0x0Fu);
    f->arg0 = (uint16_t)(b[3] | ((uint16_t)b[4] << 8));
    f->arg1 = (uint16_t)(b[5] | ((uint16_t)b[6] << 8));
}

/* Drop buf[0] (a SYNC byte whose candidate failed) and keep what follows from the next
 * SYNC byte on; the bytes in between are garbage. */
static void resync(host_rx_t *rx)
{
    uint8_t from = 1;
    uint8_t i;
    while (from < rx->len && rx->buf[from] != HOST_SYNC)
        from++;
    rx->garbage_bytes += (uint32_t)(from - 1u);
    for (i = 0; (uint8_t)(from + i) < rx->len; i++)
        rx->buf[i] = rx->buf[from + i];
    rx->len = (uint8_t)(rx->len - from);
}

uint8_t host_rx_push(host_rx_t *rx, uint8_t byte, host_frame_t *out)
{
    if (rx->len == 0u && byte != HOST_SYNC) {
        rx->garbage_bytes++;
        return 0;
    }
    if (rx->len >= HOST_FRAME_BYTES)   /* cannot happen; keeps the index in bounds */
        rx->len = 0;
    rx->buf[rx->len++] = byte;
    if (rx->len < HOST_FRAME_BYTES)
        return 0;
    if (crc16(rx->buf, HOST_FRAME_BYTES) == 0u) {
        decode(rx->buf, out);
        rx->frames++;
        rx->len = 0;
        return 1;
    }
    rx->crc_errors++;
    resync(rx);
    return 0;
}
