/* The scripted board of the C unit tests (tests/test_board.c). */
#ifndef ROBOTA_TEST_BOARD_H
#define ROBOTA_TEST_BOARD_H

#include "../board.h"

struct test_board {
    uint32_t now_ms;
    uint16_t entropy;
    unsigned caps;
    int n_launches, n_maint;
    uint16_t last_v_milli;
    uint32_t launch_ms, gone_after_ms, hit_at_ms;
    int has_ball;
    int32_t from1, from2, to1, to2;
    uint32_t start_ms, end_ms;
    bool is_button_pressed;
    const char *serial; /* NULL: the document's SIM-0001 */
};

extern struct test_board tb;

#endif
