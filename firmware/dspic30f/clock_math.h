/* Clock, baud-generator, PWM and tick arithmetic of the dsPIC30F2012 HAL, as plain C:
 * the HAL uses it at run time and the host build tests it (firmware/tools/clock_table.py
 * prints the tables of the README from these functions).
 *
 * Clock: the internal FRC oscillator, nominal 7.37 MHz, through the 16x PLL
 * (configuration FRC_PLL16): Fosc = 117.92 MHz.  A dsPIC30F takes 4 clocks per
 * instruction cycle: Fcy = Fosc / 4 = 29.48 MHz (the part's 30 MIPS maximum is not exceeded).
 * Every figure below is nominal: the FRC's own tolerance (see the datasheet's FRC
 * accuracy table) adds to each rate, the same for all of them. */
#ifndef UNDERACT_CLOCK_MATH_H
#define UNDERACT_CLOCK_MATH_H
#include <stdint.h>

#define FRC_HZ 7370000UL
#define PLL_MULTIPLIER 16UL
#define FOSC_HZ (FRC_HZ * PLL_MULTIPLIER)
#define FCY_HZ (FOSC_HZ / 4UL)

/* The core's time: Timer3 counting Fcy (prescale 1:1), extended to 32 bits in software. */
#define TICKS_PER_SECOND FCY_HZ

/* PWM: Timer2 at Fcy (prescale 1:1), period PR2 + 1 = 2048 instruction cycles: 11 bits,
 * 29.48 MHz / 2048 = 14.39 kHz. */
#define PWM_PERIOD_CYCLES 2048U
#define PWM_PR2 (PWM_PERIOD_CYCLES - 1U)

/* UART baud generator of the dsPIC30F (no high-speed mode): baud = Fcy / (16 (UxBRG + 1)).
 * uart_brg: the UxBRG value nearest to `baud`; 0xFFFF if no value is within range. */
uint16_t uart_brg(uint32_t fcy, uint32_t baud);
/* The baud rate a UxBRG value gives, rounded to the nearest whole baud. */
uint32_t uart_actual_baud(uint32_t fcy, uint16_t brg);
/* (actual - wanted) / wanted, in parts per million. */
int32_t uart_error_ppm(uint32_t fcy, uint32_t baud);

/* Board frames per second the line carries at the baud the generator really makes:
 * floor(actual baud / 100) (a 10-byte frame is 100 bit times); the core clamps CONFIGURE to it. */
uint16_t max_stream_rate(uint32_t fcy, uint32_t baud);

/* Output-compare value OCxRS for a duty magnitude 0..2047 (1/2047 of the supply):
 * round(|duty| x 2048 / 2047), so 2047 gives 2048 > PR2: the output stays high (100 %). */
uint16_t pwm_compare(int16_t duty);

#endif
