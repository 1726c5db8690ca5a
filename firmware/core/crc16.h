/* CRC-16/CCITT-FALSE: poly 0x1021, init 0xFFFF, not reflected, no final xor. */
#ifndef UNDERACT_CRC16_H
#define UNDERACT_CRC16_H
#include <stdint.h>

#define CRC16_INIT 0xFFFFu

/* Fold one byte into a running CRC. */
uint16_t crc16_update(uint16_t crc, uint8_t byte);
/* CRC of n bytes from CRC16_INIT.  n is at most a frame length: fixed time. */
uint16_t crc16(const uint8_t *p, uint8_t n);

#endif
