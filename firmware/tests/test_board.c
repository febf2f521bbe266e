/* A scripted board for the C unit tests: the clock, the hit sensor and the caps are set by the
 * test; the arm moves in straight lines like board_posix.c. */
#include "test_board.h"

#include <stdlib.h>

struct test_board tb;

static void arm_at(uint32_t t, int32_t *a, int32_t *b)
{
    int64_t f_num, f_den;
    if (t <= tb.start_ms || tb.end_ms <= tb.start_ms) {
        f_num = t >= tb.end_ms ? 1 : 0;
        f_den = 1;
    } else if (t >= tb.end_ms) {
        f_num = f_den = 1;
    } else {
        f_num = t - tb.start_ms;
        f_den = tb.end_ms - tb.start_ms;
    }
    *a = (int32_t)(tb.from1 + (tb.to1 - tb.from1) * f_num / f_den);
    *b = (int32_t)(tb.from2 + (tb.to2 - tb.from2) * f_num / f_den);
}

uint32_t board_clock_ms(void) { return tb.now_ms; }
uint16_t board_entropy(void) { return tb.entropy; }
const char *board_serial(void) { return tb.serial ? tb.serial : "SIM-0001"; }
unsigned board_caps(void) { return tb.caps; }
void board_catapult_drive(uint16_t v_milli)
{
    tb.n_launches++;
    tb.last_v_milli = v_milli;
    tb.launch_ms = tb.now_ms;
    tb.has_ball = 1;
}
void board_catapult_abort(void) { tb.has_ball = 0; }
void board_catapult_maintain(void) { tb.n_maint++; }
void board_arm_move(int32_t t1, int32_t t2, uint16_t speed_dps, uint32_t start_ms)
{
    int32_t d1, d2, far;
    arm_at(start_ms < tb.now_ms ? start_ms : tb.now_ms, &tb.from1, &tb.from2);
    tb.to1 = t1;
    tb.to2 = t2;
    d1 = labs((long)(t1 - tb.from1));
    d2 = labs((long)(t2 - tb.from2));
    far = d1 > d2 ? d1 : d2;
    tb.start_ms = start_ms;
    tb.end_ms = tb.start_ms + (uint32_t)(far / speed_dps);
}
void board_arm_hold(void)
{
    arm_at(tb.now_ms, &tb.from1, &tb.from2);
    tb.to1 = tb.from1;
    tb.to2 = tb.from2;
    tb.start_ms = tb.end_ms = tb.now_ms;
}
void board_arm_read(int32_t *t1, int32_t *t2) { arm_at(tb.now_ms, t1, t2); }
bool board_arm_is_moving(void) { return tb.now_ms < tb.end_ms; }
bool board_hit_sensor(uint32_t *t_ms)
{
    if (!tb.has_ball || !tb.hit_at_ms || tb.now_ms < tb.hit_at_ms)
        return false;
    *t_ms = tb.hit_at_ms;
    tb.hit_at_ms = 0;
    tb.has_ball = 0;
    return true;
}
bool board_ball_is_gone(void) { return !tb.has_ball || tb.now_ms >= tb.launch_ms + tb.gone_after_ms; }
bool board_ball_position(int32_t *bx, int32_t *by)
{
    *bx = 500;
    *by = 250;
    return tb.has_ball;
}
bool board_estop_pressed(void) { return tb.is_button_pressed; }
