/* The hardware interface of the Robota reference firmware: everything board-specific.
 * protocol.c calls these; a port to a new board implements them (board_posix.c for a host
 * process, board_arduino.cpp for an ATmega2560). None of them may block. */
#ifndef ROBOTA_BOARD_H
#define ROBOTA_BOARD_H

#include <stdbool.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/* Capabilities a board has fitted (the HELLO ACK's `caps`, docs/protocol.md section 7). */
enum {
    BOARD_CAP_HIT_SENSOR = 1u << 0,
    BOARD_CAP_TRIAL = 1u << 1,
    BOARD_CAP_TELEMETRY = 1u << 2,
    BOARD_CAP_MAINTENANCE = 1u << 3
};

/* Monotonic milliseconds since boot; must not go backwards (wraps after 49 days). */
uint32_t board_clock_ms(void);

/* A number that differs between boots (seeds the session id); need not be cryptographic. */
uint16_t board_entropy(void);

/* Identity for the handshake: short printable strings without spaces, `$`, `*` or `=`. */
const char *board_serial(void);
unsigned board_caps(void);

/* Catapult (right arm): start the swing into the catapult at `v_milli` / 1000 of full speed
 * (0..1000). The core times the 60 ms swing and 240 ms return itself. */
void board_catapult_drive(uint16_t v_milli);
/* E-stop during the swing: stop pushing and return the launch arm to rest. */
void board_catapult_abort(void);
/* MAINT: re-tighten the catapult (only called when BOARD_CAP_MAINTENANCE is set). */
void board_catapult_maintain(void);

/* Strike arm (left arm, racket). Angles in millidegrees. `move` moves both joints to (t1, t2)
 * from `start_ms` on (board clock), at `speed_dps` deg/s on the joint that travels further, the
 * other scaled so both arrive together (docs/protocol.md section 3, "The swing"). `start_ms`
 * is in the past when a scheduled strike's tick ran late: the move counts from then, as if a
 * hardware timer had started it on time. */
void board_arm_move(int32_t t1_mdeg, int32_t t2_mdeg, uint16_t speed_dps, uint32_t start_ms);
/* Hold the pose the arm has now (STOP, e-stop, watchdog). */
void board_arm_hold(void);
/* Where the joints are now (encoder or servo readback). */
void board_arm_read(int32_t *t1_mdeg, int32_t *t2_mdeg);
/* True while the last move has not arrived. */
bool board_arm_is_moving(void);

/* Racket sensor: true once contact happened since the last board_catapult_drive; *t_ms gets
 * the contact time (stamp it in the interrupt, not when polled). */
bool board_hit_sensor(uint32_t *t_ms);
/* True once the ball of the last launch can no longer touch the racket (passed the racket
 * plane and its reach, or fell short). */
bool board_ball_is_gone(void);
/* Ball position for telemetry, in mm (racket plane at x = 1000); false when unknown. */
bool board_ball_position(int32_t *bx_mm, int32_t *by_mm);

/* E-stop button input, true while pressed (the core latches on it). */
bool board_estop_pressed(void);

#ifdef __cplusplus
}
#endif

#endif
