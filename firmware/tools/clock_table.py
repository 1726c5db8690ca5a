"""Print the dsPIC30F2012 HAL's clock, baud-generator and PWM figures, computed by the
firmware's own arithmetic (firmware/dspic30f/clock_math.c in the host build).

    python firmware/tools/clock_table.py        (after make -C firmware)
"""
from fractions import Fraction

from underact_board_driver import firmware_c

FRC_HZ, PLL, FCY = 7_370_000, 16, 7_370_000 * 16 // 4


def main():
    lib = firmware_c.load_library()
    print(f"FRC {FRC_HZ / 1e6:.2f} MHz x PLL {PLL} = Fosc {FRC_HZ * PLL / 1e6:.2f} MHz, Fcy = Fosc / 4 = {FCY / 1e6:.2f} MHz")
    print()
    print("| baud | U1BRG | actual baud | error | max stream rate (10-byte frames/s) |")
    print("|---|---|---|---|---|")
    for baud in (115200, 230400, 460800):
        brg = lib.uart_brg(FCY, baud)
        exact = Fraction(FCY, 16 * (brg + 1))
        print(f"| {baud} | {brg} | {float(exact):.1f} | {lib.uart_error_ppm(FCY, baud) / 1e4:+.3f} % | "
              f"{lib.max_stream_rate(FCY, baud)} |")
    print()
    print(f"PWM: Timer2 at Fcy, PR2 = 2047: period 2048 cycles = {2048 / FCY * 1e6:.2f} us, {FCY / 2048 / 1e3:.3f} kHz, "
          f"11 bits; OCxRS for duty 0 / 1 / 1024 / 2046 / 2047: "
          + " / ".join(str(lib.pwm_compare(d)) for d in (0, 1, 1024, 2046, 2047)))
    for rate in (1000, 2048):
        print(f"stream {rate} Hz: {FCY / rate:.2f} Fcy cycles per sample (Timer3 ticks; the core's schedule keeps "
              f"the exact mean, each sample within one 34 ns tick of its ideal time)")


if __name__ == "__main__":
    main()
