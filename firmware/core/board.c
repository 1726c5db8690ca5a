#include "board.h"
#include "crc16.h"

static void set_watchdog(board_t *b, uint16_t ms)
{
    /* ms x ticks/s / 1000, kept as floor and remainder so the deadline is exact. */
    uint64_t num = (uint64_t)ms * (uint64_t)b->ticks_per_second;
    b->watchdog_ms = ms;
    b->watchdog_floor = (uint32_t)(num / 1000u);
    b->watchdog_rem = (uint16_t)(num % 1000u);
}

static void start_stream(board_t *b, uint16_t rate, uint32_t now)
{
    b->stream_rate = rate;
    b->sample_base = now;          /* sample 0 is due at once */
    b->sample_rem = 0;
    if (rate != 0u) {
        b->step_floor = b->ticks_per_second / rate;
        b->step_rem = b->ticks_per_second % rate;
    } else {
        b->step_floor = 0;
        b->step_rem = 0;
    }
}

void board_init(board_t *b, uint32_t ticks_per_second, uint16_t max_stream_rate)
{
    host_rx_init(&b->rx);
    b->ticks_per_second = ticks_per_second == 0u ? 1u : ticks_per_second;
    b->max_stream_rate = max_stream_rate;
    b->enable_request = 0;
    b->referenced = 0;
    b->zeroed = 0;
    b->fault = 0;
    b->watchdog_tripped = 1;       /* no DRIVE yet */
    b->drive_seen = 0;
    b->duty_request[0] = 0;
    b->duty_request[1] = 0;
    b->last_drive = 0;
    set_watchdog(b, DEFAULT_WATCHDOG_MS);
    b->offset[0] = 0;
    b->offset[1] = 0;
    b->seq = 0;
    start_stream(b, 0, 0);
    b->frames_accepted = 0;
    b->frames_rejected = 0;
    b->watchdog_trips = 0;
    b->last_rejection = REJECT_NONE;
    compact_rx_init(&b->crx);
    b->compact = 0;
    b->compact_seen = 0;
    b->rx_position = 0;
    b->last_compact_end = 0;
    b->overlapped = 0;
}

uint8_t board_receive(board_t *b, uint8_t byte, host_frame_t out[2])
{
    host_frame_t f;
    /* compact DRIVEs only in compact mode: run on 9-byte traffic, the compact receiver
     * would find a false pair about once in 7 x 10^7 bytes (computed: two CRC-8 and marker
     * passes and the SEQ rule) */
    uint8_t n = b->compact ? compact_rx_push(&b->crx, byte, out) : 0u;
    if (n) {
        b->last_compact_end = b->rx_position;
        b->compact_seen = 1;
    }
    if (host_rx_push(&b->rx, byte, &f)) {
        if (b->compact_seen && (int32_t)(b->rx_position - 8u - b->last_compact_end) <= 0)
            b->overlapped++;
        else {
            if (n < 2u)
                out[n++] = f;
            if (b->compact)        /* a frame boundary: a compact DRIVE may follow at once */
                compact_rx_anchor(&b->crx, (uint8_t)(f.seq + 1u));
        }
    }
    b->rx_position++;
    return n;
}

static int16_t as_int16(uint16_t v)
{
    return (int16_t)(v >= 0x8000u ? (int32_t)v - 0x10000 : (int32_t)v);
}

static uint8_t duty_in_range(uint16_t raw)
{
    int16_t d = as_int16(raw);
    return (uint8_t)(d >= -DUTY_FULL_SCALE && d <= DUTY_FULL_SCALE);
}

uint8_t board_frame_problem(const host_frame_t *f)
{
    if (f->command == CMD_DRIVE) {
        if (f->flags & (uint8_t)~DRIVE_ENABLE & 0x0Fu)
            return REJECT_DRIVE_FLAGS;
        if (!duty_in_range(f->arg0) || !duty_in_range(f->arg1))
            return REJECT_DRIVE_DUTY;
        return REJECT_NONE;
    }
    if (f->command == CMD_CONFIGURE && (f->flags & (uint8_t)~CONFIGURE_COMPACT & 0x0Fu))
        return REJECT_CONFIGURE_FLAGS;
    if (f->flags != 0u && f->command != CMD_CONFIGURE)
        return REJECT_FLAGS;
    if (f->command == CMD_ZERO)
        return (f->arg0 == 0u && f->arg1 == 0u) ? REJECT_NONE : REJECT_ZERO_ARGS;
    if (f->command == CMD_CONFIGURE)
        return f->arg1 >= 1u ? REJECT_NONE : REJECT_WATCHDOG_ZERO;
    return REJECT_UNKNOWN_COMMAND;
}

uint8_t board_apply(board_t *b, const host_frame_t *f, uint32_t now, uint16_t c1, uint16_t c2)
{
    uint8_t problem = board_frame_problem(f);
    if (problem != REJECT_NONE) {
        b->frames_rejected++;
        b->last_rejection = problem;
        return 0;
    }
    b->frames_accepted++;
    if (f->command == CMD_DRIVE) {
        uint8_t enable = (uint8_t)(f->flags & DRIVE_ENABLE);
        b->last_drive = now;
        b->drive_seen = 1;
        b->watchdog_tripped = 0;
        b->zeroed = 0;
        b->enable_request = (uint8_t)(enable && b->referenced);
        if (!enable)
            b->fault = 0;          /* DRIVE without ENABLE acknowledges a fault */
        b->duty_request[0] = as_int16(f->arg0);
        b->duty_request[1] = as_int16(f->arg1);
    } else if (f->command == CMD_ZERO) {
        b->offset[0] = c1;
        b->offset[1] = c2;
        b->zeroed = 1;
        b->referenced = 1;
    } else {                       /* CMD_CONFIGURE, the only other valid command */
        /* compact frames are half as long: twice the 10-byte frames' limit */
        uint32_t limit = (f->flags & CONFIGURE_COMPACT) ? 2u * (uint32_t)b->max_stream_rate : b->max_stream_rate;
        uint16_t rate = (uint16_t)(f->arg0 < limit ? f->arg0 : limit);
        if ((f->flags & CONFIGURE_COMPACT) && !b->compact) {
            /* a fresh start for the compact receiver, anchored after this frame */
            compact_rx_anchor(&b->crx, (uint8_t)(f->seq + 1u));
        }
        b->compact = (uint8_t)(f->flags & CONFIGURE_COMPACT);
        if (rate != b->stream_rate)
            start_stream(b, rate, now);
        set_watchdog(b, f->arg1);
    }
    return 1;
}

uint8_t board_bridge_enabled(const board_t *b)
{
    return (uint8_t)(b->enable_request && !b->fault);
}

int16_t board_applied_duty(const board_t *b, uint8_t bridge)
{
    if (!board_bridge_enabled(b) || b->watchdog_tripped || bridge > 1u)
        return 0;
    return b->duty_request[bridge];
}

uint8_t board_flags(const board_t *b)
{
    uint8_t f = 0;
    if (board_bridge_enabled(b))
        f |= FLAG_ENABLED;
    if (b->watchdog_tripped)
        f |= FLAG_WATCHDOG;
    if (b->fault)
        f |= FLAG_FAULT;
    if (b->zeroed)
        f |= FLAG_ZEROED;
    return f;
}

uint16_t board_register(const board_t *b, uint8_t which, uint16_t raw)
{
    return (uint16_t)(raw - b->offset[which ? 1 : 0]);
}

void board_fault(board_t *b)
{
    b->fault = 1;
}

uint8_t board_latch(board_t *b, uint16_t c1, uint16_t c2, uint8_t *out)
{
    uint16_t r1 = board_register(b, 0, c1);
    uint16_t r2 = board_register(b, 1, c2);
    uint16_t ds = (uint16_t)(((uint16_t)board_applied_duty(b, 0) & 0x0FFFu) |
                             ((uint16_t)board_flags(b) << 12));
    uint16_t crc;
    if (b->compact) {
        compact_encode_board(b->seq, r1, r2, board_flags(b), out);
        b->seq = (uint8_t)(b->seq + 1u);
        return COMPACT_FRAME_BYTES;
    }
    out[0] = BOARD_SYNC;
    out[1] = b->seq;
    out[2] = (uint8_t)(r1 & 0xFFu);
    out[3] = (uint8_t)(r1 >> 8);
    out[4] = (uint8_t)(r2 & 0xFFu);
    out[5] = (uint8_t)(r2 >> 8);
    out[6] = (uint8_t)(ds & 0xFFu);
    out[7] = (uint8_t)(ds >> 8);
    crc = crc16(out, 8);
    out[8] = (uint8_t)(crc >> 8);
    out[9] = (uint8_t)(crc & 0xFFu);
    b->seq = (uint8_t)(b->seq + 1u);
    return BOARD_FRAME_BYTES;
}

static uint8_t watchdog_armed(const board_t *b)
{
    return (uint8_t)(b->drive_seen && !b->watchdog_tripped);
}

/* now is at or past last_drive + floor + rem / 1000, i.e. elapsed >= ceil(watchdog ticks) */
static uint8_t watchdog_due(const board_t *b, uint32_t now)
{
    uint32_t elapsed = now - b->last_drive;
    if (!watchdog_armed(b))
        return 0;
    return (uint8_t)(elapsed > b->watchdog_floor || (elapsed == b->watchdog_floor && b->watchdog_rem == 0u));
}

/* now is at or past sample_base + sample_rem / rate */
static uint8_t sample_due(const board_t *b, uint32_t now)
{
    int32_t ahead = (int32_t)(now - b->sample_base);
    if (b->stream_rate == 0u)
        return 0;
    return (uint8_t)(ahead > 0 || (ahead == 0 && b->sample_rem == 0u));
}

/* The due sample's exact time is at or before the watchdog deadline's. */
static uint8_t sample_first(const board_t *b)
{
    int32_t gap = (int32_t)((b->last_drive + b->watchdog_floor) - b->sample_base);
    if (gap != 0)
        return (uint8_t)(gap > 0);
    /* same tick: compare rem / 1000 with sample_rem / rate; both products < 2^26 */
    return (uint8_t)((uint32_t)b->watchdog_rem * b->stream_rate >= b->sample_rem * 1000u);
}

static void trip(board_t *b)
{
    b->watchdog_tripped = 1;
    b->watchdog_trips++;
}

uint8_t board_check_watchdog(board_t *b, uint32_t now)
{
    if (!watchdog_due(b, now))
        return 0;
    trip(b);
    return 1;
}

uint32_t board_watchdog_remaining(const board_t *b, uint32_t now)
{
    uint32_t ceil_ticks = b->watchdog_floor + (b->watchdog_rem ? 1u : 0u);
    uint32_t elapsed = now - b->last_drive;
    if (!watchdog_armed(b))
        return 0xFFFFFFFFu;
    return elapsed >= ceil_ticks ? 0u : ceil_ticks - elapsed;
}

uint32_t board_sample_remaining(const board_t *b, uint32_t now)
{
    int32_t ahead;
    uint32_t due;
    if (b->stream_rate == 0u)
        return 0xFFFFFFFFu;
    due = b->sample_base + (b->sample_rem ? 1u : 0u);   /* first whole tick at or after it */
    ahead = (int32_t)(due - now);
    return ahead <= 0 ? 0u : (uint32_t)ahead;
}

uint8_t board_poll(board_t *b, uint32_t now, uint16_t c1, uint16_t c2, uint8_t *out)
{
    uint8_t sent = 0;
    if (watchdog_due(b, now) && !(sample_due(b, now) && sample_first(b)))
        trip(b);
    if (sample_due(b, now)) {
        sent = board_latch(b, c1, c2, out);
        b->sample_base += b->step_floor;
        b->sample_rem += b->step_rem;
        if (b->sample_rem >= b->stream_rate) {
            b->sample_rem -= b->stream_rate;
            b->sample_base++;
        }
    }
    if (watchdog_due(b, now) && !(sample_due(b, now) && sample_first(b)))
        trip(b);
    return sent;
}

uint32_t board_sizeof(void)
{
    return (uint32_t)sizeof(board_t);
}
