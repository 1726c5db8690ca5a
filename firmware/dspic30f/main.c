/* The dsPIC30F2012 HAL: clock, UART1, software quadrature decoding, OC1/OC2 PWM, the
 * tick and alarm timers and the H-bridge fault input, around the portable core
 * (../core).  Kept thin: every protocol rule is in the core, tested on the host.
 *
 * Written against the dsPIC30F2012 datasheet and the dsPIC30F family reference manual
 * for Microchip XC16.  It has not been compiled for the dsPIC: XC16 is not in this
 * workspace's environment (see ../README.md).
 *
 * Interrupt priorities (nesting on, the reset default):
 *   7  CN (encoders), INT0 (bridge fault: outputs off at once)
 *   6  Timer3 overflow (upper 16 bits of the tick)
 *   5  UART1 RX, UART1 TX, Timer1 (alarm): every call into the core happens here, at one
 *      level, so core calls never preempt each other and need no locks.
 * The main loop only clears the hardware watchdog.
 *
 * Time: Timer3 counts Fcy (29.48 MHz nominal) from 0 to 0xFFFF, its overflow interrupt
 * counts the upper word: a 32-bit tick of 33.9 ns that wraps every 145.7 s (the core is
 * wrap-safe; it is called at least every 2.2 ms).  Timer1 is a one-shot alarm set to the
 * core's next sample or watchdog deadline, whichever is first (at most 2.2 ms ahead), so
 * samples are latched within the interrupt latency of their exact time. */
#include <xc.h>
#include <stdint.h>

#include "../core/board.h"
#include "board_pins.h"
#include "clock_math.h"

#ifndef LINE_BAUD
#define LINE_BAUD 115200UL
#endif

/* Configuration words (names as in XC16's p30F2012.h). */
_FOSC(CSW_FSCM_OFF & FRC_PLL16);                 /* FRC 7.37 MHz x 16 = 117.92 MHz, Fcy 29.48 MHz */
_FWDT(WDT_ON & WDTPSA_8 & WDTPSB_2);             /* ~32 ms nominal: a hung firmware resets, bridges off */
_FBORPOR(PBOR_ON & BORV_27 & PWRT_64 & MCLR_EN);
_FGS(CODE_PROT_OFF);

/* XC16's interrupt attribute (the host syntax check's stub header defines its own). */
#ifndef HAL_ISR
#define HAL_ISR(name) void __attribute__((__interrupt__, no_auto_psv)) name(void)
#endif

#define TX_RING 32u                              /* three board frames */

static board_t board;
static volatile uint16_t tick_hi;
static volatile uint16_t enc_count[2];           /* raw 16-bit counters, written only by the CN ISR */
static volatile uint16_t enc_errors;             /* impossible A/B transitions (an edge was missed) */
static uint8_t enc_last;
static volatile uint8_t fault_seen;
static uint8_t tx_ring[TX_RING];
static uint8_t tx_head, tx_tail;
static uint16_t tx_dropped;

/* ------------------------------------------------------------------ time */
static uint32_t ticks(void)
{
    uint16_t hi, lo;
    uint8_t ipl = (uint8_t)SRbits.IPL;
    SRbits.IPL = 7;                              /* a few cycles: read both words together */
    hi = tick_hi;
    lo = TMR3;
    if (IFS0bits.T3IF && lo < 0x8000u)           /* wrapped, its interrupt not yet taken */
        hi++;
    SRbits.IPL = ipl & 7u;
    return ((uint32_t)hi << 16) | lo;
}

HAL_ISR(_T3Interrupt)
{
    tick_hi++;
    IFS0bits.T3IF = 0;
}

/* Timer1 one-shot: interrupt after `cycles` (1..65535) instruction cycles. */
static void arm_alarm(uint32_t now)
{
    uint32_t wait = board_sample_remaining(&board, now);
    uint32_t wd = board_watchdog_remaining(&board, now);
    if (wd < wait)
        wait = wd;
    if (wait > 60000u)
        wait = 60000u;                           /* 2 ms: look again */
    if (wait < 16u)
        wait = 16u;                              /* past the ISR's own exit */
    T1CONbits.TON = 0;
    TMR1 = 0;
    PR1 = (uint16_t)wait;
    IFS0bits.T1IF = 0;
    T1CONbits.TON = 1;
}

/* ------------------------------------------------------------------ outputs */
static void bridges_off(void)
{
    EN1_LAT = 0;
    EN2_LAT = 0;
    OC1RS = 0;
    OC2RS = 0;
}

static void apply_outputs(void)
{
    int16_t d1, d2;
    if (!board_bridge_enabled(&board) || FAULT_ACTIVE()) {
        bridges_off();
        return;
    }
    d1 = board_applied_duty(&board, 0);
    d2 = board_applied_duty(&board, 1);
    DIR1_LAT = d1 < 0;
    DIR2_LAT = d2 < 0;
    OC1RS = pwm_compare(d1);                     /* takes effect at the next PWM period */
    OC2RS = pwm_compare(d2);
    EN1_LAT = 1;                                 /* enabled with duty 0: the bridge brakes */
    EN2_LAT = 1;
}

/* ------------------------------------------------------------------ serial */
static void tx_queue(const uint8_t *frame, uint8_t len)
{
    uint8_t i, used = (uint8_t)((tx_head - tx_tail) & (TX_RING - 1u));
    if (used + len > TX_RING - 1u) {
        tx_dropped++;                            /* the host sees the SEQ gap */
        return;
    }
    for (i = 0; i < len; i++) {
        tx_ring[tx_head] = frame[i];
        tx_head = (uint8_t)((tx_head + 1u) & (TX_RING - 1u));
    }
    IEC0bits.U1TXIE = 1;
}

HAL_ISR(_U1TXInterrupt)
{
    IFS0bits.U1TXIF = 0;
    while (!U1STAbits.UTXBF && tx_tail != tx_head) {     /* at most the 4-byte FIFO */
        U1TXREG = tx_ring[tx_tail];
        tx_tail = (uint8_t)((tx_tail + 1u) & (TX_RING - 1u));
    }
    if (tx_tail == tx_head)
        IEC0bits.U1TXIE = 0;
}

HAL_ISR(_U1RXInterrupt)
{
    host_frame_t f[2];
    uint8_t applied = 0, n, i;
    uint32_t now = ticks();
    IFS0bits.U1RXIF = 0;
    while (U1STAbits.URXDA) {                    /* at most the 4-byte FIFO */
        n = board_receive(&board, (uint8_t)U1RXREG, f);   /* 9-byte and compact frames */
        for (i = 0; i < n; i++)
            applied |= board_apply(&board, &f[i], now, enc_count[0], enc_count[1]);
    }
    if (U1STAbits.OERR)
        U1STAbits.OERR = 0;                      /* bytes lost: the CRC and resync deal with it */
    if (applied) {
        apply_outputs();
        arm_alarm(now);                          /* a CONFIGURE may start streaming, a DRIVE arms the watchdog */
    }
}

/* ------------------------------------------------------------------ the alarm: samples, watchdog, fault */
HAL_ISR(_T1Interrupt)
{
    uint8_t frame[BOARD_FRAME_BYTES];
    uint8_t n, len;
    uint32_t now = ticks();
    IFS0bits.T1IF = 0;
    if (fault_seen || FAULT_ACTIVE()) {          /* latched in the core while the input is active */
        fault_seen = 0;
        board_fault(&board);
    }
    for (n = 0; n < 2u && (len = board_poll(&board, now, enc_count[0], enc_count[1], frame)) != 0u; n++)
        tx_queue(frame, len);                    /* 10 bytes, or 5 in compact mode */
    apply_outputs();
    arm_alarm(now);
}

HAL_ISR(_INT0Interrupt)
{
    bridges_off();                               /* at once, before the core hears of it */
    fault_seen = 1;
    IFS0bits.INT0IF = 0;
    IFS0bits.T1IF = 1;                           /* run the alarm now: FAULT goes into the core */
}

/* ------------------------------------------------------------------ encoders: x4 quadrature in software */
/* index: previous AB (2 bits) << 2 | present AB; value: +1, -1, 0 (no move) or 2 (both
 * lines changed: an edge was missed, the count cannot tell which way). */
static const int8_t quad_step[16] = {0, +1, -1, 2, -1, 0, 2, +1, +1, 2, 0, -1, 2, -1, +1, 0};

HAL_ISR(_CNInterrupt)
{
    uint16_t port = ENC_PORT;
    uint8_t now1 = (uint8_t)((port >> ENC1_SHIFT) & 3u);
    uint8_t now2 = (uint8_t)((port >> ENC2_SHIFT) & 3u);
    int8_t s1 = quad_step[((enc_last & 3u) << 2) | now1];
    int8_t s2 = quad_step[(((enc_last >> 2) & 3u) << 2) | now2];
    IFS0bits.CNIF = 0;
    if (s1 == 2) enc_errors++; else enc_count[0] = (uint16_t)(enc_count[0] + (uint16_t)(int16_t)s1);
    if (s2 == 2) enc_errors++; else enc_count[1] = (uint16_t)(enc_count[1] + (uint16_t)(int16_t)s2);
    enc_last = (uint8_t)(now1 | (now2 << 2));
}

/* ------------------------------------------------------------------ set-up */
static void init_pins(void)
{
    LATB = 0;                                    /* EN low before the pins become outputs */
    LATD = 0;
    ADPCFG = 0xFFFFu;                            /* RB pins digital */
    TRISB = TRISB_VALUE;
    TRISD = TRISD_VALUE;
}

static void init_pwm(void)
{
    T2CON = 0;                                   /* Timer2: Fcy, prescale 1:1 */
    PR2 = PWM_PR2;                               /* 2048 cycles: 14.39 kHz, 11 bits */
    OC1R = OC1RS = 0;
    OC2R = OC2RS = 0;
    OC1CON = 0x0006;                             /* OCM = 110: PWM, fault pin off, Timer2 */
    OC2CON = 0x0006;
    T2CONbits.TON = 1;
}

static void init_timers(void)
{
    T3CON = 0;                                   /* Timer3: Fcy, 1:1, free running */
    PR3 = 0xFFFFu;
    TMR3 = 0;
    IPC1bits.T3IP = 6;
    IFS0bits.T3IF = 0;
    IEC0bits.T3IE = 1;
    T3CONbits.TON = 1;
    T1CON = 0;                                   /* Timer1: Fcy, 1:1, one-shot alarm */
    IPC0bits.T1IP = 5;
    IEC0bits.T1IE = 1;
}

static void init_uart(void)
{
    U1MODE = 0;                                  /* 8N1, ALTIO = 0 (U1RX/U1TX) */
    U1BRG = uart_brg(FCY_HZ, LINE_BAUD);
    U1STA = 0;                                   /* TX interrupt when a byte moves to the shift register;
                                                    RX interrupt per byte */
    IPC2bits.U1RXIP = 5;
    IPC2bits.U1TXIP = 5;
    IFS0bits.U1RXIF = 0;
    IEC0bits.U1RXIE = 1;
    U1MODEbits.UARTEN = 1;
    U1STAbits.UTXEN = 1;
}

static void init_inputs(void)
{
    uint16_t port = ENC_PORT;
    enc_last = (uint8_t)(((port >> ENC1_SHIFT) & 3u) | (((port >> ENC2_SHIFT) & 3u) << 2));
    ENC_CN_ENABLE();
    IPC3bits.CNIP = 7;
    IFS0bits.CNIF = 0;
    IEC0bits.CNIE = 1;
    INTCON2bits.INT0EP = 1;                      /* falling edge: the fault line is active low */
    IPC0bits.INT0IP = 7;
    IFS0bits.INT0IF = 0;
    IEC0bits.INT0IE = 1;
}

int main(void)
{
    init_pins();
    board_init(&board, TICKS_PER_SECOND, max_stream_rate(FCY_HZ, LINE_BAUD));
    init_pwm();
    init_timers();
    init_uart();
    init_inputs();
    IFS0bits.T1IF = 1;                           /* first alarm now */
    for (;;)
        ClrWdt();
}
