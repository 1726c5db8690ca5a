/* The pin map the HAL assumes, in one place.  ASSUMED, not read from the board's
 * schematic (which we do not have): check every line against the board and the
 * dsPIC30F2012 pin diagram (datasheet DS70139) before the first power-up with motors.
 *
 * function                 pin (port bit)           peripheral
 * host serial RX / TX      RF2 / RF3                UART1, U1RX / U1TX (ALTIO = 0)
 * encoder 1 (shoulder) A/B RB2 / RB3                change notification CN4 / CN5
 * encoder 2 (elbow) A/B    RB4 / RB5                change notification CN6 / CN7
 * H-bridge 1 PWM           RD0                      OC1, PWM on Timer2
 * H-bridge 2 PWM           RD1                      OC2, PWM on Timer2
 * H-bridge 1 / 2 DIR       RB6 / RB7                digital out: 1 = negative duty
 * H-bridge 1 / 2 EN        RB8 / RB9                digital out: 0 = all switches off (coast)
 * H-bridge fault           RA11                     INT0, active low (falling edge)
 * ICSP (PGD / PGC)         RB0 / RB1                kept free for the programmer
 *
 * The dsPIC30F2012 has no quadrature-encoder peripheral, so the HAL decodes A/B in
 * software on change-notification interrupts (x4).  RB pins are analog at reset: the
 * HAL sets ADPCFG to make them digital. */
#ifndef UNDERACT_BOARD_PINS_H
#define UNDERACT_BOARD_PINS_H

#define ENC_PORT        PORTB
#define ENC1_SHIFT      2          /* RB2 = A, RB3 = B */
#define ENC2_SHIFT      4          /* RB4 = A, RB5 = B */
#define ENC_CN_ENABLE() do { CNEN1bits.CN4IE = 1; CNEN1bits.CN5IE = 1; \
                             CNEN1bits.CN6IE = 1; CNEN1bits.CN7IE = 1; } while (0)

#define DIR1_LAT        LATBbits.LATB6
#define DIR2_LAT        LATBbits.LATB7
#define EN1_LAT         LATBbits.LATB8
#define EN2_LAT         LATBbits.LATB9
/* TRISB: outputs RB6..RB9, inputs the rest */
#define TRISB_VALUE     0xFC3Fu
#define TRISD_VALUE     0xFFFCu    /* RD0, RD1 out */

#define FAULT_ACTIVE()  (PORTAbits.RA11 == 0)

#endif
