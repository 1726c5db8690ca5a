/* A stand-in for XC16's <xc.h>, for the host only: it declares, as plain variables, the
 * special-function registers and bits that ../main.c uses, so that gcc can check main.c
 * as C (types, conversions, unused code) with the host's warnings.  It checks nothing
 * about the real registers: their names and bit positions are checked only by XC16 against
 * p30F2012.h.  Not for the dsPIC build. */
#ifndef UNDERACT_HOST_STUB_XC_H
#define UNDERACT_HOST_STUB_XC_H
#include <stdint.h>

#define SFR16(name) extern volatile uint16_t name
#define BITS(name, ...) extern volatile struct { __VA_ARGS__ } name

SFR16(TMR1); SFR16(PR1); SFR16(T1CON); SFR16(TMR3); SFR16(PR3); SFR16(T3CON); SFR16(PR2); SFR16(T2CON);
SFR16(OC1R); SFR16(OC1RS); SFR16(OC1CON); SFR16(OC2R); SFR16(OC2RS); SFR16(OC2CON);
SFR16(U1MODE); SFR16(U1STA); SFR16(U1BRG); SFR16(U1TXREG); SFR16(U1RXREG);
SFR16(PORTB); SFR16(LATB); SFR16(LATD); SFR16(TRISB); SFR16(TRISD); SFR16(ADPCFG);

BITS(T1CONbits, unsigned TON : 1;);
BITS(T2CONbits, unsigned TON : 1;);
BITS(T3CONbits, unsigned TON : 1;);
BITS(SRbits, unsigned IPL : 3;);
BITS(IFS0bits, unsigned T1IF : 1; unsigned T3IF : 1; unsigned U1RXIF : 1; unsigned U1TXIF : 1;
     unsigned CNIF : 1; unsigned INT0IF : 1;);
BITS(IEC0bits, unsigned T1IE : 1; unsigned T3IE : 1; unsigned U1RXIE : 1; unsigned U1TXIE : 1;
     unsigned CNIE : 1; unsigned INT0IE : 1;);
BITS(IPC0bits, unsigned T1IP : 3; unsigned INT0IP : 3;);
BITS(IPC1bits, unsigned T3IP : 3;);
BITS(IPC2bits, unsigned U1RXIP : 3; unsigned U1TXIP : 3;);
BITS(IPC3bits, unsigned CNIP : 3;);
BITS(INTCON2bits, unsigned INT0EP : 1;);
BITS(U1MODEbits, unsigned UARTEN : 1;);
BITS(U1STAbits, unsigned UTXBF : 1; unsigned URXDA : 1; unsigned OERR : 1; unsigned UTXEN : 1;);
BITS(CNEN1bits, unsigned CN4IE : 1; unsigned CN5IE : 1; unsigned CN6IE : 1; unsigned CN7IE : 1;);
BITS(LATBbits, unsigned LATB6 : 1; unsigned LATB7 : 1; unsigned LATB8 : 1; unsigned LATB9 : 1;);
BITS(PORTAbits, unsigned RA11 : 1;);

/* configuration words and the watchdog instruction */
#define _FOSC(x) extern int underact_stub_fosc
#define _FWDT(x) extern int underact_stub_fwdt
#define _FBORPOR(x) extern int underact_stub_fborpor
#define _FGS(x) extern int underact_stub_fgs
void ClrWdt(void);
#define HAL_ISR(name) void name(void); void name(void)

#endif
