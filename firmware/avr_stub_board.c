/* The smallest board that links the protocol core for an ATmega2560, so `make avr` can print
 * what the core costs in flash and RAM. It does no I/O: board_arduino.cpp is the real port. */
#include "board.h"
#include "protocol.h"

static volatile uint32_t ticks_ms;
static volatile uint8_t uart_byte;

uint32_t board_clock_ms(void) { return ticks_ms; }
uint16_t board_entropy(void) { return (uint16_t)ticks_ms; }
const char *board_serial(void) { return "AVR-0001"; }
unsigned board_caps(void) { return BOARD_CAP_HIT_SENSOR | BOARD_CAP_TRIAL | BOARD_CAP_TELEMETRY; }
void board_catapult_drive(uint16_t v_milli) { uart_byte = (uint8_t)v_milli; }
void board_catapult_abort(void) { uart_byte = 0; }
void board_catapult_maintain(void) {}
void board_arm_move(int32_t t1, int32_t t2, uint16_t speed_dps, uint32_t start_ms)
{
    uart_byte = (uint8_t)(t1 + t2 + (int32_t)speed_dps + (int32_t)start_ms);
}
void board_arm_hold(void) {}
void board_arm_read(int32_t *t1, int32_t *t2) { *t1 = *t2 = 0; }
bool board_arm_is_moving(void) { return false; }
bool board_hit_sensor(uint32_t *t_ms) { *t_ms = ticks_ms; return false; }
bool board_ball_is_gone(void) { return true; }
bool board_ball_position(int32_t *bx, int32_t *by) { *bx = *by = 0; return false; }
bool board_estop_pressed(void) { return false; }

int main(void)
{
    static robota r;
    robota_init(&r);
    for (;;) {
        const uint8_t *out;
        uint8_t b = uart_byte;
        robota_feed(&r, &b, 1);
        robota_tick(&r);
        robota_tx_consume(&r, robota_tx_peek(&r, &out, 64));
    }
}
