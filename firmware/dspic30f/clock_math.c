#include "clock_math.h"

uint16_t uart_brg(uint32_t fcy, uint32_t baud)
{
    uint32_t div, brg_plus_1;
    if (baud == 0u)
        return 0xFFFFu;
    div = 16u * baud;
    brg_plus_1 = (fcy + div / 2u) / div;          /* nearest */
    if (brg_plus_1 == 0u || brg_plus_1 > 0x10000u)
        return 0xFFFFu;
    return (uint16_t)(brg_plus_1 - 1u);
}

uint32_t uart_actual_baud(uint32_t fcy, uint16_t brg)
{
    uint32_t div = 16u * ((uint32_t)brg + 1u);
    return (fcy + div / 2u) / div;
}

int32_t uart_error_ppm(uint32_t fcy, uint32_t baud)
{
    uint16_t brg = uart_brg(fcy, baud);
    /* exact: actual = fcy / (16 (brg + 1)); error = fcy / (16 (brg + 1) baud) - 1 */
    int64_t den = 16 * ((int64_t)brg + 1) * (int64_t)baud;
    int64_t num = ((int64_t)fcy - den) * 1000000;
    if (baud == 0u || brg == 0xFFFFu)
        return INT32_MIN;
    return (int32_t)((num + (num >= 0 ? den / 2 : -den / 2)) / den);
}

uint16_t max_stream_rate(uint32_t fcy, uint32_t baud)
{
    uint16_t brg = uart_brg(fcy, baud);
    uint32_t div, rate;
    if (brg == 0xFFFFu)
        return 0;
    div = 16u * ((uint32_t)brg + 1u) * 100u;      /* floor(fcy / (16 (brg + 1)) / 100) */
    rate = fcy / div;
    return (uint16_t)(rate > 0xFFFFu ? 0xFFFFu : rate);
}

uint16_t pwm_compare(int16_t duty)
{
    uint32_t mag = (uint32_t)(duty < 0 ? -(int32_t)duty : (int32_t)duty);
    if (mag > 2047u)
        mag = 2047u;
    return (uint16_t)((mag * PWM_PERIOD_CYCLES + 1023u) / 2047u);
}
