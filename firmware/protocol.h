/* The robot side of the Robota serial protocol 1.2 (docs/protocol.md): framing, CRC, parser,
 * reply memory, trial-id memory, commands, telemetry, watchdog and e-stop. No I/O and no heap: bytes come in
 * through robota_feed, go out through the TX ring the board drains; hardware is board.h. */
#ifndef ROBOTA_PROTOCOL_H
#define ROBOTA_PROTOCOL_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#define ROBOTA_PROTO_MAJOR 1
#define ROBOTA_PROTO_MINOR 2
/* "major.minor" as the HELLO ACK and ERR VERSION write it. */
#define ROBOTA_PROTO "1.2"
#ifndef ROBOTA_FW_VERSION
#define ROBOTA_FW_VERSION "ref-1.2.0"
#endif

/* Section 2: a receiver accepts every frame up to 512 bytes from `$` to `\n`. */
#define ROBOTA_FRAME_MAX 512
/* Section 4: the last 64 (seq, body) pairs and their replies. */
#define ROBOTA_MEMORY_SLOTS 64
/* Bytes shared by the remembered replies; the oldest is forgotten when a new one needs its
 * room. 64 x 160 holds 64 of the longest replies but HELLO's (which has its own buffer) and a
 * repeated TRIAL's state=done ACK (about 170 bytes, rare). A
 * small MCU may build with less (docs/firmware.md, "RAM"). */
#ifndef ROBOTA_MEMORY_POOL
#define ROBOTA_MEMORY_POOL (64 * 160)
#endif
/* Section 10: records of the last 32 trials. */
#define ROBOTA_RESULTS 32
/* Section 4, "Trial ids": the ids of the last 256 launches with an id in this boot, so a copy
 * of a TRIAL that arrives long after its reply left the memory never launches again. */
#define ROBOTA_LAUNCH_IDS 256
/* Outgoing bytes waiting for the UART. */
#ifndef ROBOTA_TX_BUF
#define ROBOTA_TX_BUF 2048
#endif
/* Longest frame the robot sends; the HELLO ACK is the longest (section 2). */
#define ROBOTA_OUT_MAX 256

/* Robota 1 constants (docs/protocol.md sections 3, 5, 8). */
#define ROBOTA_WDOG_MS 250u
#define ROBOTA_DTMAX_MS 2000u
#define ROBOTA_TELMAX_HZ 1000u
#define ROBOTA_SSPD_DPS 450u
#define ROBOTA_TRACK_DPS 500u
#define ROBOTA_DRIVE_LATENCY_MS 20u
#define ROBOTA_LAUNCH_SWING_MS 60u
#define ROBOTA_LAUNCH_RETURN_MS 240u
#define ROBOTA_THETA_MIN_MDEG (-105000L)
#define ROBOTA_THETA_MAX_MDEG 21270L

typedef enum { LA_IDLE, LA_LAUNCHING, LA_RETURNING } robota_launch_arm;
typedef enum { SA_IDLE, SA_TRACKING, SA_STRIKING, SA_STOPPED } robota_strike_arm;
typedef enum { OUT_HIT, OUT_MISS, OUT_ABORTED, OUT_UNKNOWN } robota_outcome;
typedef enum { WHY_NONE, WHY_ESTOP, WHY_WATCHDOG } robota_why;

/* One trial: the in-flight launch, and the records RESULT answers from. */
typedef struct {
    uint32_t id; /* 0: teleoperated, not kept */
    uint32_t tl_ms;
    uint32_t ts_ms;
    int32_t t1_mdeg, t2_mdeg;
    uint16_t v_milli;
    uint8_t has_strike;
    uint8_t out; /* robota_outcome */
    uint8_t why; /* robota_why */
} robota_trial;

typedef struct {
    uint16_t seq;
    uint16_t body_len;
    uint32_t body_hash; /* FNV-1a of the body after `seq `, with its CRC below: equal frames */
    uint16_t body_crc;
    uint16_t reply_off;
    uint16_t reply_len; /* 0: free slot */
} robota_memory_slot;

typedef struct {
    /* Parser. */
    char rx[ROBOTA_FRAME_MAX];
    uint16_t rx_len;
    uint8_t rx_state; /* 0 hunting for `$`, 1 inside a frame */
    uint32_t n_bad_frames;
    uint32_t n_frames;
    uint32_t n_tx_dropped;

    /* Output ring. */
    uint8_t tx[ROBOTA_TX_BUF];
    uint16_t tx_head, tx_len;
    char out[ROBOTA_OUT_MAX];
    uint16_t out_len;
    bool out_overflow;

    /* Reply memory (section 4). */
    robota_memory_slot memory[ROBOTA_MEMORY_SLOTS];
    uint8_t memory_next;
    uint16_t pool_next;
    char pool[ROBOTA_MEMORY_POOL];
    /* The HELLO that opened the session, and its reply, kept apart so a retry always finds it. */
    bool has_hello;
    robota_memory_slot hello;
    char hello_reply[ROBOTA_OUT_MAX];

    /* Session, clocks, safety. */
    uint32_t now_ms;
    uint16_t sid; /* 0: no session */
    uint16_t next_sid;
    uint16_t unsolicited_seq;
    uint32_t last_rx_ms;
    uint16_t wdog_ms; /* ROBOTA_WDOG_MS unless the board sets another after robota_init */
    bool is_watchdog_armed;
    bool is_estop_latched;
    bool was_button_pressed;

    /* Telemetry (section 6). */
    uint16_t tel_hz;
    uint32_t tel_start_ms;
    uint32_t tel_k; /* next sample index: due at tel_start_ms + k * 1000 / hz */

    /* Arms. */
    uint8_t la; /* robota_launch_arm */
    uint32_t la_until_ms;
    uint8_t sa; /* robota_strike_arm */
    int32_t target_t1_mdeg, target_t2_mdeg;

    /* The launch in progress and a scripted strike it waits for. */
    bool has_trial;
    robota_trial trial;
    bool is_strike_scheduled;
    bool trial_owns_arm;
    uint32_t strike_at_ms;
    int32_t strike_t1_mdeg, strike_t2_mdeg;

    /* Records (section 10: last 32). */
    robota_trial results[ROBOTA_RESULTS];
    uint8_t results_next;
    uint8_t n_results;

    /* Launch ids of this boot, a ring (section 4: the trial id is the idempotency key). */
    uint32_t launch_ids[ROBOTA_LAUNCH_IDS];
    uint16_t launch_ids_next;
    uint16_t n_launch_ids;
} robota;

/* CRC-16/CCITT-FALSE (section 2). */
uint16_t robota_crc16(const uint8_t *data, size_t n);

/* Boot: clear everything, send EVT BOOT (seq 0). */
void robota_init(robota *r);
/* Bytes from the host, in order; any chunking. */
void robota_feed(robota *r, const uint8_t *data, size_t n);
/* Timers: scripted strikes, outcomes, telemetry, watchdog, e-stop button. Call often (>= 1 kHz
 * for the +-1 ms strike onset of section 10). */
void robota_tick(robota *r);
/* Output: up to `max` contiguous bytes ready to write; then say how many were written. */
size_t robota_tx_peek(const robota *r, const uint8_t **data, size_t max);
void robota_tx_consume(robota *r, size_t n);

#ifdef __cplusplus
}
#endif

#endif
