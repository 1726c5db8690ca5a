/* CRC-8 of the compact frames: poly 0x2F, not reflected, no final xor, the
 * initial value chosen per direction (compact.py). */
#ifndef UNDERACT_CRC8_H
#define UNDERACT_CRC8_H
#include <stdint.h>

#define CRC8_POLY 0x2Fu
#define COMPACT_BOARD_CRC_INIT 0xFFu
#define COMPACT_HOST_CRC_INIT 0x5Au

uint8_t crc8(const uint8_t *p, uint8_t n, uint8_t init);

#endif
