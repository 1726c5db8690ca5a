/* The board's rules of PROTOCOL.md as a portable state machine: DRIVE / ZERO / CONFIGURE,
 * the watchdog, ENABLE / ZEROED / FAULT, the 16-bit counters and the streaming schedule.
 *
 * No register access, no dynamic memory, no loops that depend on the input: every call
 * takes a bounded time.  Time is a free-running uint32 tick count of the HAL's timer
 * (ticks_per_second given at init); every comparison is wrap-safe.  The encoder counts
 * are the raw 16-bit hardware counters; ZERO stores them as offsets (the counting ISR is
 * never written to).
 *
 * A HAL uses it like this:
 *   UART receive:   if (host_rx_push(&b.rx, byte, &f)) board_apply(&b, &f, now, c1, c2);
 *   timer tick:     while (board_poll(&b, now, c1, c2, frame)) uart_send(frame, 10);
 *   bridge fault:   board_fault(&b);
 *   outputs:        board_bridge_enabled(&b), board_applied_duty(&b, 0 or 1)
 *
 * firmware.py (BoardFirmware) is the reference; tests/test_firmware_core.py drives both
 * with the same byte streams and clocks and asserts identical bytes and states. */
#ifndef UNDERACT_BOARD_H
#define UNDERACT_BOARD_H
#include <stdint.h>
#include "host_rx.h"
#include "compact_rx.h"

/* Why an intact host frame was refused (board_t.last_rejection). */
enum board_rejection {
    REJECT_NONE = 0,
    REJECT_DRIVE_FLAGS = 1,      /* DRIVE with flag bits other than ENABLE */
    REJECT_DRIVE_DUTY = 2,       /* DRIVE duty outside -2047..2047 */
    REJECT_FLAGS = 3,            /* ZERO or CONFIGURE with non-zero flags */
    REJECT_ZERO_ARGS = 4,        /* ZERO with non-zero arguments */
    REJECT_WATCHDOG_ZERO = 5,    /* CONFIGURE with watchdog time 0 */
    REJECT_UNKNOWN_COMMAND = 6,
    REJECT_CONFIGURE_FLAGS = 7   /* CONFIGURE with flag bits other than COMPACT */
};

/* CONFIGURE flag: stream compact board frames (the compact set, compact.py). */
#define CONFIGURE_COMPACT 0x1u

typedef struct {
    host_rx_t rx;                 /* the receiver of host frames */
    uint32_t ticks_per_second;
    uint16_t max_stream_rate;     /* frames/s the line carries; CONFIGURE clamps to it */

    uint8_t enable_request;       /* last DRIVE had ENABLE (and the board was referenced) */
    uint8_t referenced;           /* a ZERO was applied since power-up */
    uint8_t zeroed;               /* ZEROED flag */
    uint8_t fault;                /* FAULT latch */
    uint8_t watchdog_tripped;     /* WATCHDOG flag */
    uint8_t drive_seen;           /* a DRIVE was accepted since power-up */
    int16_t duty_request[2];
    uint32_t last_drive;          /* tick of the last accepted DRIVE */
    uint16_t watchdog_ms;
    uint32_t watchdog_floor;      /* watchdog time in ticks = floor + rem / 1000 */
    uint16_t watchdog_rem;

    uint16_t offset[2];           /* raw counters at the last ZERO */
    uint8_t seq;                  /* SEQ of the next board frame */

    uint16_t stream_rate;         /* frames/s, 0: not streaming */
    uint32_t sample_base;         /* sample k is due at sample_base + sample_rem / rate ticks */
    uint32_t sample_rem;
    uint32_t step_floor;          /* ticks_per_second / rate */
    uint32_t step_rem;            /* ticks_per_second % rate */

    uint32_t frames_accepted;
    uint32_t frames_rejected;     /* intact frames with a meaning the board refuses */
    uint32_t watchdog_trips;
    uint8_t last_rejection;       /* enum board_rejection */

    compact_rx_t crx;             /* the receiver of compact DRIVE frames, beside rx */
    uint8_t compact;              /* CONFIGURE asked for compact board frames */
    uint8_t compact_seen;         /* a compact frame was taken since power-up */
    uint32_t rx_position;         /* bytes received so far (wraps) */
    uint32_t last_compact_end;    /* position of the last byte of the last compact frame taken */
    uint32_t overlapped;          /* 9-byte frames refused: they began inside a compact frame */
} board_t;

/* Power-up state.  ticks_per_second: 1..60000000 (the watchdog time in ticks must fit
 * 32 bits, and every interval the core compares must stay under 2^31 ticks). */
void board_init(board_t *b, uint32_t ticks_per_second, uint16_t max_stream_rate);

/* The whole receive path for one byte: the 9-byte receiver and, in compact mode (after a
 * CONFIGURE with COMPACT), the compact receiver side by side; a 9-byte frame that begins at or before the last byte of a compact frame
 * already taken is refused (on compact data the 9-byte receiver checks a CRC-16 at every
 * SYNC byte, and a random pass would apply a ZERO or CONFIGURE nobody sent).  Returns how
 * many frames (0..2) the byte completed, in out[]; apply each with board_apply. */
uint8_t board_receive(board_t *b, uint8_t byte, host_frame_t out[2]);

/* Why an intact frame must be refused (REJECT_NONE: it is valid). */
uint8_t board_frame_problem(const host_frame_t *f);
/* Apply a frame that completed at tick `now`; c1, c2 the raw counters then.
 * Returns 1 when accepted, 0 when refused (nothing changes but the counters). */
uint8_t board_apply(board_t *b, const host_frame_t *f, uint32_t now, uint16_t c1, uint16_t c2);

/* Latch a board frame now (counters, applied duty, flags) into out[10]; SEQ advances.
 * Returns its length: 10, or 5 for a compact frame. */
uint8_t board_latch(board_t *b, uint16_t c1, uint16_t c2, uint8_t *out);
/* The watchdog and the streaming schedule at tick `now`, in time order (a sample due at
 * the same instant as the watchdog deadline is latched first).  Writes at most one frame
 * into out[10] and returns its length (10 or 5), 0 if none; call again while it returns a
 * length to catch up. */
uint8_t board_poll(board_t *b, uint32_t now, uint16_t c1, uint16_t c2, uint8_t *out);
/* Trip the watchdog if its deadline has passed by `now`, regardless of samples; 1 if it tripped. */
uint8_t board_check_watchdog(board_t *b, uint32_t now);
/* Ticks from `now` until the watchdog trips (0: due now); 0xFFFFFFFF: not armed. */
uint32_t board_watchdog_remaining(const board_t *b, uint32_t now);
/* Ticks from `now` until the next sample is due (0: due now); 0xFFFFFFFF: not streaming.
 * With board_watchdog_remaining, what a HAL needs to set its alarm timer. */
uint32_t board_sample_remaining(const board_t *b, uint32_t now);
/* An H-bridge fault: latched until a DRIVE without ENABLE. */
void board_fault(board_t *b);

/* Outputs. */
uint8_t board_bridge_enabled(const board_t *b);   /* switches driven; 0: all off, coasting */
int16_t board_applied_duty(const board_t *b, uint8_t bridge);   /* bridge 0 or 1 */
uint8_t board_flags(const board_t *b);            /* FLAG_* bits */
uint16_t board_register(const board_t *b, uint8_t which, uint16_t raw);  /* counter as sent */

/* sizeof(board_t), for a host that allocates the state itself (the ctypes binding checks
 * its mirror of the layout against it). */
uint32_t board_sizeof(void);

#endif
