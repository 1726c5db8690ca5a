#include "crc8.h"

uint8_t crc8(const uint8_t *p, uint8_t n, uint8_t init)
{
    uint8_t crc = init;
    uint8_t i, k;
    for (i = 0; i < n; i++) {
        crc ^= p[i];
        for (k = 0; k < 8u; k++)
            crc = (uint8_t)((crc & 0x80u) ? (uint8_t)(crc << 1) ^ CRC8_POLY : (uint8_t)(crc << 1));
    }
    return crc;
}
