#define _POSIX_C_SOURCE 200809L
/* Unit tests of the protocol core (protocol.c) on the scripted board: CRC, framing edge cases,
 * the reply memory, the order of checks, safety, and a replay of every byte-for-byte frame of
 * docs/protocol.md (the Makefile extracts them into build/; nothing here retypes them). */
#include "../protocol.h"
#include "test_board.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static robota r;
static int n_checks, n_failed;
static char got[65536];

#define CHECK(cond, ...)                                                                     \
    do {                                                                                     \
        n_checks++;                                                                          \
        if (!(cond)) {                                                                       \
            n_failed++;                                                                      \
            printf("FAIL %s:%d: ", __FILE__, __LINE__);                                      \
            printf(__VA_ARGS__);                                                             \
            printf("\n");                                                                    \
        }                                                                                    \
    } while (0)

/* Everything the robot sent since the last call, as one string. */
static const char *drain(void)
{
    const uint8_t *p;
    size_t n, len = 0;
    while ((n = robota_tx_peek(&r, &p, sizeof got - 1 - len)) > 0) {
        memcpy(got + len, p, n);
        len += n;
        robota_tx_consume(&r, n);
    }
    got[len] = 0;
    return got;
}

static void feed(const char *s) { robota_feed(&r, (const uint8_t *)s, strlen(s)); }

static const char *frame_of(const char *body)
{
    static char f[1024];
    uint16_t crc = robota_crc16((const uint8_t *)body, strlen(body));
    snprintf(f, sizeof f, "$%s*%04X\n", body, crc);
    return f;
}

/* Send one command, return the robot's output. */
static const char *cmd(const char *body)
{
    drain();
    feed(frame_of(body));
    return drain();
}

static void boot(unsigned caps)
{
    memset(&tb, 0, sizeof tb);
    tb.caps = caps;
    tb.entropy = 7921;
    tb.gone_after_ms = 900;
    robota_init(&r);
    drain();
}

/* Robot time passes with the host keeping the link alive (a PING every 100 ms). */
static void advance_alive(uint32_t ms)
{
    uint32_t i;
    for (i = 0; i < ms; i++) {
        if (i % 100 == 99)
            feed(frame_of("60000 PING"));
        tb.now_ms++;
        robota_tick(&r);
    }
}

static void advance(uint32_t ms)
{
    uint32_t i;
    for (i = 0; i < ms; i++) {
        tb.now_ms++;
        robota_tick(&r);
    }
}

#define ALL_CAPS (BOARD_CAP_HIT_SENSOR | BOARD_CAP_TRIAL | BOARD_CAP_TELEMETRY | BOARD_CAP_MAINTENANCE)

static void hello(void) { cmd("1 HELLO proto=1.2 host=t nonce=00000001"); }

static void test_crc(void)
{
    CHECK(robota_crc16((const uint8_t *)"123456789", 9) == 0x29B1, "CRC check value");
    CHECK(robota_crc16((const uint8_t *)"", 0) == 0xFFFF, "CRC of nothing is the initial value");
}

static void test_framing(void)
{
    char big[700];
    size_t i, n_bad;
    boot(ALL_CAPS);
    CHECK(strstr(cmd("2 PING"), "$2 ACK cmd=PING") != NULL, "PING answered");
    /* \r\n */
    drain();
    feed("$3 PING*");
    {
        char f[64];
        snprintf(f, sizeof f, "%04X\r\n", robota_crc16((const uint8_t *)"3 PING", 6));
        feed(f);
    }
    CHECK(strstr(drain(), "$3 ACK cmd=PING") != NULL, "\\r\\n accepted");
    /* lower-case hex refused (0xF164 is STATE's check in the doc example, seq 3) */
    drain();
    n_bad = r.n_bad_frames;
    feed("$3 STATE*f164\n");
    CHECK(drain()[0] == 0 && r.n_bad_frames == n_bad + 1, "lower-case hex refused silently");
    feed("$3 STATE*F164\n");
    CHECK(strstr(drain(), "$3 ACK cmd=STATE") != NULL, "upper-case accepted");
    /* bad check: silent */
    feed("$4 PING*0000\n");
    CHECK(drain()[0] == 0, "bad check dropped without a reply");
    /* resync: noise, then a `$` inside a partial frame */
    feed("garbage\n$5 PIN$");
    feed(frame_of("6 PING") + 1);
    CHECK(strstr(drain(), "$6 ACK cmd=PING") != NULL && !strstr(got, "$5"), "resync on `$`");
    /* a frame of exactly 512 bytes is accepted, 513 refused, and the next one parses */
    {
        const char *head = "7 PING pad=";
        size_t pad = 512 - 1 - strlen(head) - 6; /* `$` + body + `*XXXX\n` */
        char body[600];
        strcpy(body, head);
        /* values are at most 64 chars: pad with several keys */
        (void)pad;
        strcpy(body, "7 PING");
        while (strlen(body) + 1 + 6 < 512 - 70)
            strcat(body, " k" "=0123456789012345678901234567890123456789012345678901234567890123");
        /* k repeated would be a duplicate key: rename them */
        {
            char *p = body;
            char c = 'a';
            while ((p = strstr(p, " k=")) != NULL) {
                p[1] = c++;
                p += 3;
            }
        }
        while (strlen(body) + 7 < 512) {
            size_t l = strlen(body);
            if (l + 7 + 4 > 512)
                break;
            strcat(body, " z=");
            while (strlen(body) + 7 < 512)
                strcat(body, "1");
        }
        CHECK(strlen(frame_of(body)) == 512, "test frame is 512 bytes (%zu)", strlen(frame_of(body)));
        CHECK(strstr(cmd(body), "$7 ACK cmd=PING") != NULL, "512-byte frame accepted");
        body[0] = '8';
        strcat(body, "1");
        CHECK(strlen(frame_of(body)) == 513, "test frame is 513 bytes");
        CHECK(cmd(body)[0] == 0, "513-byte frame dropped");
        CHECK(strstr(cmd("9 PING"), "$9 ACK") != NULL, "parses again after an overlong frame");
    }
    /* duplicate key, bad grammar */
    CHECK(cmd("10 SET t1=1 t1=2")[0] == 0, "duplicate key dropped");
    CHECK(cmd("11 ping")[0] == 0, "lower-case verb dropped");
    CHECK(cmd("65536 PING")[0] == 0, "seq over 65535 dropped");
    CHECK(cmd("12 PING k=")[0] == 0, "empty value dropped");
    /* byte by byte equals one chunk */
    {
        const char *f = frame_of("13 STATE");
        char one[4096];
        drain();
        for (i = 0; f[i]; i++)
            robota_feed(&r, (const uint8_t *)f + i, 1);
        strcpy(one, drain());
        feed(frame_of("13 STATE"));
        CHECK(strcmp(one, drain()) == 0, "byte-by-byte feed answers like a chunk (from memory)");
    }
    /* a long run of `$` and of bytes without `$`: parsed, nothing answered */
    memset(big, '$', sizeof big - 1);
    big[sizeof big - 1] = 0;
    for (i = 0; i < 200; i++)
        feed(big);
    memset(big, 'x', sizeof big - 1);
    for (i = 0; i < 200; i++)
        feed(big);
    CHECK(drain()[0] == 0, "noise answered with nothing");
    CHECK(strstr(cmd("14 PING"), "$14 ACK") != NULL, "still parses after noise");
}

static void test_memory(void)
{
    const char *out;
    char first[512];
    int i;
    boot(ALL_CAPS);
    hello();
    strcpy(first, cmd("2 LAUNCH v=0.900 id=5"));
    CHECK(tb.n_launches == 1 && strstr(first, "EVT ev=LAUNCHED"), "launched once");
    out = cmd("2 LAUNCH v=0.900 id=5");
    CHECK(tb.n_launches == 1, "a retry does not launch again");
    CHECK(strcmp(out, strstr(first, "$2 ACK")) == 0, "retry answered byte for byte");
    /* same seq, other body: executed (BUSY: a ball is in flight) */
    CHECK(strstr(cmd("2 LAUNCH v=0.800 id=6"), "code=BUSY retry=") != NULL, "same seq, new body");
    /* the memory holds 64: the 65th command later forgets the first */
    cmd("100 PING");
    for (i = 0; i < 64; i++) {
        char b[32];
        snprintf(b, sizeof b, "%d STATE", 200 + i);
        cmd(b);
    }
    tb.now_ms += 5;
    out = cmd("100 PING");
    CHECK(strstr(out, "t=5.000") != NULL, "forgotten after 64 others: executed again (%s)", out);
    /* HELLO: a retry answers from memory with the same sid; a new one clears memory */
    {
        char h[512], h2[512];
        boot(ALL_CAPS);
        strcpy(h, cmd("1 HELLO proto=1.2 host=t nonce=AAAAAAAA"));
        cmd("2 TELEM hz=10");
        tb.now_ms += 3;
        strcpy(h2, cmd("1 HELLO proto=1.2 host=t nonce=AAAAAAAA"));
        CHECK(strcmp(h, h2) == 0 && r.tel_hz == 10, "HELLO retry from memory");
        cmd("3 PING");
        out = cmd("1 HELLO proto=1.2 host=t nonce=BBBBBBBB");
        CHECK(strstr(out, "sid=7922") != NULL && strstr(h, "sid=7921") != NULL, "new sid");
        CHECK(r.tel_hz == 0, "new HELLO sets telemetry to 0");
        tb.now_ms += 4;
        out = cmd("3 PING");
        CHECK(strstr(out, "t=7.000") != NULL, "new HELLO forgot the replies (%s)", out);
        CHECK(strstr(cmd("4 HELLO proto=2.0 host=t nonce=1"), "code=VERSION proto=1.2") != NULL,
              "major mismatch");
    }
}

static void test_checks(void)
{
    boot(BOARD_CAP_HIT_SENSOR); /* no trial, telemetry, maintenance */
    CHECK(strstr(cmd("2 FLY"), "code=UNKNOWN_CMD") != NULL, "unknown verb first");
    CHECK(strstr(cmd("3 TRIAL"), "code=UNSUPPORTED") != NULL, "UNSUPPORTED before NO_SESSION");
    CHECK(strstr(cmd("4 MAINT"), "code=UNSUPPORTED") != NULL, "MAINT without maintenance");
    CHECK(strstr(cmd("5 LAUNCH"), "code=NO_SESSION") != NULL, "NO_SESSION before BAD_ARG");
    CHECK(strstr(cmd("6 STATE"), "$6 ACK") != NULL, "STATE without a session");
    CHECK(strstr(cmd("7 ESTOP"), "EVT ev=ESTOP why=host") != NULL, "ESTOP without a session");
    hello();
    CHECK(strstr(cmd("8 LAUNCH sid=1"), "code=NO_SESSION") != NULL, "wrong sid");
    CHECK(strstr(cmd("9 LAUNCH"), "code=BAD_ARG") != NULL, "BAD_ARG before ESTOP");
    CHECK(strstr(cmd("10 LAUNCH v=2"), "code=ESTOP") != NULL, "ESTOP before RANGE");
    CHECK(strstr(cmd("11 STOP"), "$11 ACK cmd=STOP") != NULL, "STOP while latched");
    CHECK(strstr(cmd("12 RESET"), "EVT ev=ESTOP_RESET") != NULL, "RESET releases");
    CHECK(strstr(cmd("13 RESET"), "ESTOP_RESET") == NULL, "RESET unlatched: no event");
    CHECK(strstr(cmd("14 LAUNCH v=1.0001"), "code=RANGE") != NULL, "RANGE past 1.000");
    CHECK(strstr(cmd("15 SET t1=21.271 t2=0"), "code=RANGE") != NULL, "RANGE past 21.27");
    CHECK(strstr(cmd("16 SET t1=21.27 t2=-105"), "ACK cmd=SET t1=21.270 t2=-105.000") != NULL,
          "limits accepted");
    CHECK(strstr(cmd("17 SET t1=1e3 t2=0"), "code=BAD_ARG") != NULL, "no exponent");
    CHECK(strstr(cmd("18 LAUNCH v=0.5"), "$18 ACK") != NULL, "launch");
    CHECK(strstr(cmd("19 LAUNCH v=0.5"), "code=BUSY retry=") != NULL, "BUSY with retry");
    CHECK(strstr(cmd("20 RESULT"), "code=BAD_ARG") != NULL, "RESULT without id");
    CHECK(strstr(cmd("21 RESULT id=77"), "code=UNKNOWN_TRIAL id=77") != NULL, "unknown trial");
}

static void test_trial_without_sid(void)
{
    boot(ALL_CAPS);
    hello();
    CHECK(strstr(cmd("2 TRIAL id=9 v=0.9 dt=300 t1=0 t2=21.27"), "ACK cmd=TRIAL id=9") != NULL,
          "TRIAL without sid (a 1.0 host) is accepted");
}

/* Section 4, "Trial ids" (1.2): a repeated id never launches again, however late it comes. */
static void test_trial_ids(void)
{
    const char *out;
    char first[512], body[96];
    int i;
    boot(ALL_CAPS);
    hello();
    tb.hit_at_ms = 600;
    out = cmd("2 TRIAL id=9 v=0.9 dt=300 t1=0 t2=21.27");
    CHECK(tb.n_launches == 1 && strstr(out, "EVT ev=LAUNCHED id=9"), "launched %s", out);
    advance_alive(5);
    out = cmd("3 TRIAL id=9 v=0.9 dt=300 t1=0 t2=21.27");
    CHECK(strncmp(out, "$3 ACK cmd=TRIAL id=9 t=0.000 state=pending*", 44) == 0,
          "in flight: pending with the launch time (%s)", out);
    advance_alive(1500);
    drain();
    for (i = 0; i < 120; i++) { /* far past the 64 remembered replies */
        snprintf(body, sizeof body, "%d PING", 1000 + i);
        cmd(body);
    }
    strcpy(first, cmd("2 TRIAL id=9 v=0.9 dt=300 t1=0 t2=21.27"));
    CHECK(tb.n_launches == 1 && !strstr(first, "LAUNCHED"), "the same bytes 120 frames later");
    CHECK(strstr(first, "$2 ACK cmd=TRIAL id=9 t=0.000 state=done out=hit v=0.900 dt=300.000 "
                        "t1=0.000 t2=21.270 tl=0.000 ts=300.000*") == first,
          "done with the record's fields (%s)", first);
    CHECK(strstr(cmd("4 TRIAL id=9 v=0.1 dt=0 t1=0 t2=0"), "state=done") != NULL,
          "other fields, the same id");
    /* Order of checks: after BAD_ARG, before ESTOP and RANGE. */
    CHECK(strstr(cmd("5 TRIAL id=9 v=0.9"), "code=BAD_ARG") != NULL, "BAD_ARG first");
    cmd("6 ESTOP");
    CHECK(strstr(cmd("7 TRIAL id=9 v=0.9 dt=99999 t1=0 t2=21.27"), "state=done") != NULL,
          "before ESTOP and RANGE");
    CHECK(strstr(cmd("8 LAUNCH v=0.5"), "code=ESTOP") != NULL, "id 0 is never repeated");
    cmd("9 RESET");
    advance_alive(400);
    /* 40 launches: the record of id 9 is gone (32 kept), the id is not. */
    for (i = 0; i < 40; i++) {
        snprintf(body, sizeof body, "%d LAUNCH v=0.5 id=%d", 100 + i, 1000 + i);
        out = cmd(body);
        CHECK(strstr(out, "LAUNCHED") != NULL, "launch %d", i);
        tb.has_ball = 0;
        advance_alive(301);
    }
    out = cmd("10 TRIAL id=9 v=0.9 dt=300 t1=0 t2=21.27");
    CHECK(strncmp(out, "$10 ERR cmd=TRIAL code=REPEATED id=9*", 37) == 0, "REPEATED %s", out);
    CHECK(strstr(cmd("11 LAUNCH v=0.5 id=1039"), "$11 ACK cmd=LAUNCH id=1039 t=") != NULL,
          "a repeated LAUNCH answered with its state");
    CHECK(tb.n_launches == 41, "no launch for a repeat (%d)", tb.n_launches);
    /* A 1.0 host counts from 1 on every connection: its HELLO forgets the ids. */
    cmd("12 HELLO proto=1.0 host=old");
    CHECK(strstr(cmd("13 TRIAL id=9 v=0.9 dt=300 t1=0 t2=21.27"), "LAUNCHED") != NULL,
          "a 1.0 host's reused id launches");
    /* A reboot forgets them too (the host never resends a launched id, section 4). */
    boot(ALL_CAPS);
    hello();
    CHECK(strstr(cmd("2 TRIAL id=9 v=0.9 dt=300 t1=0 t2=21.27"), "LAUNCHED") != NULL,
          "a new boot");
    printf("launch ids kept: %d (%zu bytes)\n", ROBOTA_LAUNCH_IDS, sizeof r.launch_ids);
}

static void test_trial_and_safety(void)
{
    const char *out;
    boot(ALL_CAPS);
    hello();
    tb.hit_at_ms = 700;
    out = cmd("2 TRIAL id=9 v=0.9 dt=300 t1=0 t2=21.27 sid=7921");
    CHECK(strstr(out, "EVT ev=LAUNCHED id=9") < strstr(out, "$2 ACK cmd=TRIAL id=9 t=0.000"),
          "LAUNCHED before the ACK");
    CHECK(strstr(cmd("3 RESULT id=9"), "state=pending id=9") != NULL, "pending");
    CHECK(strstr(cmd("4 STRIKE t1=0 t2=0"), "code=BUSY") != NULL, "the trial owns the arm");
    drain();
    advance_alive(299);
    CHECK(strstr(drain(), "STRIKE_STARTED") == NULL, "no strike before dt");
    advance(1);
    drain();
    CHECK(strstr(got, "STRIKE_STARTED t=300.000 t1=0.000 t2=21.270 id=9 dt=300.000") != NULL,
          "onset exactly at dt: %s", got);
    advance_alive(400);
    out = drain();
    CHECK(strstr(out, "EVT ev=HIT id=9 t=700.000") != NULL, "hit %s", out);
    CHECK(strstr(out, "out=hit v=0.900 dt=300.000 t1=0.000 t2=21.270 tl=0.000 ts=300.000") != NULL,
          "TRIAL_DONE %s", out);
    CHECK(strstr(cmd("8 RESULT id=9"), "state=done id=9 out=hit") != NULL, "done");
    /* watchdog: once per silence, aborts a launch in progress */
    advance_alive(400);
    cmd("9 LAUNCH v=0.5 id=10");
    drain();
    advance(250);
    CHECK(drain()[0] == 0, "no trip at exactly wdog");
    advance(1);
    out = drain();
    CHECK(strstr(out, "EVT ev=WATCHDOG silent=251") != NULL, "tripped");
    CHECK(strstr(out, "out=aborted") && strstr(out, "why=watchdog"), "aborted by watchdog %s", out);
    CHECK(strstr(out, "WATCHDOG") < strstr(out, "TRIAL_DONE"), "WATCHDOG before TRIAL_DONE");
    advance(2000);
    CHECK(strstr(drain(), "WATCHDOG") == NULL, "once per silence");
    CHECK(strstr(cmd("10 STATE"), "sa=stopped") != NULL, "sa=stopped");
    advance(251);
    CHECK(strstr(drain(), "WATCHDOG") != NULL, "re-armed by a valid frame");
    /* e-stop button during a launch */
    cmd("11 PING");
    advance(400);
    cmd("12 LAUNCH v=0.5 id=11");
    tb.is_button_pressed = true;
    advance(1);
    out = drain();
    CHECK(strstr(out, "ev=ESTOP why=button") && strstr(out, "why=estop"), "button %s", out);
    CHECK(strstr(cmd("13 RESET"), "ESTOP_RESET") != NULL, "reset");
    advance(1);
    CHECK(strstr(cmd("14 STATE"), "es=1") != NULL, "a held button latches again");
    tb.is_button_pressed = false;
}

static void test_telemetry(void)
{
    const char *out;
    int n = 0;
    boot(ALL_CAPS);
    hello();
    CHECK(strstr(cmd("2 TELEM hz=5000"), "hz=1000") != NULL, "clamped to telmax");
    cmd("3 TELEM hz=50");
    advance(99);
    out = drain();
    for (; (out = strstr(out, " TEL ")) != NULL; out++)
        n++;
    CHECK(n == 5, "50 Hz over 100 ms gives 5 samples (%d)", n);
    /* A late tick owes the samples it missed; a stalled link skips its backlog. */
    cmd("4 TELEM hz=1000");
    robota_tick(&r);
    drain();
    tb.now_ms += 10;
    robota_tick(&r);
    out = drain();
    for (n = 0; (out = strstr(out, " TEL ")) != NULL; out++)
        n++;
    CHECK(n == 10, "10 ms late at 1000 Hz: the 10 samples owed (%d)", n);
    tb.now_ms += 30;
    robota_tick(&r);
    out = drain();
    for (n = 0; (out = strstr(out, " TEL ")) != NULL; out++)
        n++;
    CHECK(n == 1, "30 periods behind: the backlog skipped (%d)", n);
}

static void test_longest_frame_fits_a_1_0_host(void)
{
    const char *out;
    boot(ALL_CAPS);
    tb.serial = "A-SERIAL-NUMBER-LONGER-THAN-SIXTEEN";
    tb.entropy = 65535;
    robota_init(&r);
    tb.now_ms = 4294967295u;
    out = cmd("65535 HELLO proto=1.0 host=old");
    CHECK(strstr(out, "serial=A-SERIAL-NUMBER- ") != NULL, "serial cut to 16: %s", out);
    CHECK(strlen(out) <= 250, "HELLO ACK within 250 bytes (%zu)", strlen(out));
    printf("longest HELLO ACK: %zu bytes\n", strlen(out));
    tb.serial = NULL;
}

static void test_sizes(void)
{
    printf("sizeof(robota) = %zu bytes (rx %d, tx %d, reply pool %d, memory %zu, results %zu, "
           "launch ids %zu)\n",
           sizeof(robota), ROBOTA_FRAME_MAX, ROBOTA_TX_BUF, ROBOTA_MEMORY_POOL,
           sizeof r.memory, sizeof r.results, sizeof r.launch_ids);
}

/* Every frame shown in docs/protocol.md: its check is right and the parser accepts it. */
static void test_doc_frames(const char *path)
{
    FILE *f = fopen(path, "r");
    char line[1024];
    int n = 0;
    CHECK(f != NULL, "open %s", path);
    if (!f)
        return;
    boot(ALL_CAPS);
    while (fgets(line, sizeof line, f)) {
        char *star = strrchr(line, '*');
        unsigned shown;
        uint32_t bad = r.n_bad_frames, ok = r.n_frames;
        line[strcspn(line, "\n")] = 0;
        if (!star || sscanf(star + 1, "%4X", &shown) != 1)
            continue;
        CHECK(robota_crc16((const uint8_t *)line + 1, (size_t)(star - line - 1)) == shown,
              "check of %s", line);
        feed(line);
        feed("\n");
        CHECK(r.n_bad_frames == bad && r.n_frames == ok + 1, "parser accepts %s", line);
        n++;
    }
    fclose(f);
    CHECK(n >= 40, "found the doc's frames (%d)", n);
    printf("doc frames checked: %d\n", n);
}

/* Section 11 replayed. The listing is a capture from the simulator (whose clock, for the
 * capture, counted whole ms like this firmware's). Each host line is fed at the robot time the
 * listing shows for it, the firmware ticking every ms in between, and every robot frame it sends
 * is compared, in order, with the listing's robot lines: byte for byte, except the times the
 * firmware cannot produce (a fraction: the ball's contact; and the watchdog, which this
 * firmware trips at its first tick past 250 ms and reports as measured, 251). */
#define SESSION_LINES 300

static char lines[SESSION_LINES][512];

static void strip_times(const char *in, char *out)
{
    const char *p = in;
    while (*p && *p != '*') {
        if (p[0] == ' ' && ((p[1] == 't' && p[2] == '=') || !strncmp(p + 1, "silent=", 7))) {
            p++;
            while (*p && *p != ' ' && *p != '*')
                p++;
            continue;
        }
        *out++ = *p++;
    }
    *out = 0;
}

static double time_of(const char *line)
{
    const char *t = strstr(line, " t=");
    return t ? atof(t + 3) : -1.0;
}

static int has_fraction(const char *line)
{
    double t = time_of(line);
    return t >= 0 && t != (double)(long)t;
}

static void compare_frame(const char *want, const char *have)
{
    if (has_fraction(want) || strstr(want, "ev=WATCHDOG")) {
        char a[512], b[512];
        strip_times(want, a);
        strip_times(have, b);
        CHECK(strcmp(a, b) == 0, "\n  want %s\n  have %s", want, have);
    } else {
        CHECK(strcmp(want, have) == 0, "\n  want %s\n  have %s", want, have);
    }
}

static long seq_of(const char *line) { return atol(line + 3); } /* "> $123 ..." */

static const char *verb_of(const char *line) { return strchr(line + 3, ' ') + 1; }

static int starts(const char *s, const char *prefix) { return !strncmp(s, prefix, strlen(prefix)); }

/* The robot time of host line `i`, as test_wire.py reads it: its reply's `t` (not a repeated
 * TRIAL's, which is the launch's), or the event or first sample it causes, or the latest robot
 * time before it. */
static double host_time(int n, int i, double latest)
{
    const char *verb = verb_of(lines[i]);
    int j, reply = -1;
    for (j = i + 1; j < n && reply < 0; j++) {
        const char *v = verb_of(lines[j]);
        if (lines[j][0] == '<' && (starts(v, "ACK ") || starts(v, "ERR ")) &&
            seq_of(lines[j]) == seq_of(lines[i]))
            reply = j;
    }
    if (reply >= 0 && !strstr(lines[reply], " state=") && !starts(verb, "RESULT") &&
        time_of(lines[reply]) >= 0)
        return time_of(lines[reply]);
    if (reply >= 0 && (starts(verb, "ESTOP*") || starts(verb, "RESET*"))) {
        const char *ev = starts(verb, "ESTOP*") ? "ev=ESTOP " : "ev=ESTOP_RESET ";
        for (j = i + 1; j < reply; j++)
            if (lines[j][0] == '<' && strstr(lines[j], ev))
                return time_of(lines[j]);
    }
    if (starts(verb, "TELEM ") && !starts(verb, "TELEM hz=0*")) {
        for (j = i + 1; j < n; j++)
            if (lines[j][0] == '<' && starts(verb_of(lines[j]), "TEL "))
                return time_of(lines[j]);
    }
    return latest;
}

/* The first whole ms at or after `t` (a ms tick's view of a time with a fraction). */
static uint32_t ceil_ms(double t) { return (uint32_t)t + (t > (double)(uint32_t)t); }

/* Ticks (and sends nothing) until `t_ms`, collecting what the robot says. */
static void tick_to(uint32_t t_ms, char *said, size_t room)
{
    while (tb.now_ms < t_ms) {
        tb.now_ms++;
        robota_tick(&r);
        strncat(said, drain(), room - strlen(said) - 1);
    }
}

static void test_doc_session(const char *path)
{
    static char said[65536];
    int n = 0, i, n_robot = 0, n_compared = 0;
    double latest = 0, last = 0, end = 0;
    char *save = NULL, *fr;
    FILE *f = fopen(path, "r");
    CHECK(f != NULL, "open %s", path);
    if (!f)
        return;
    while (n < SESSION_LINES && fgets(lines[n], sizeof lines[n], f)) {
        lines[n][strcspn(lines[n], "\n")] = 0;
        n++;
    }
    fclose(f);
    memset(&tb, 0, sizeof tb);
    tb.caps = ALL_CAPS;
    tb.gone_after_ms = 900;
    for (i = 0; i < n; i++) {
        const char *sid = strstr(lines[i], "ACK cmd=HELLO sid=");
        if (lines[i][0] == '<' && sid && !tb.entropy)
            tb.entropy = (uint16_t)atoi(sid + 18); /* the robot's session counter: the doc's */
        if (lines[i][0] == '<' && strstr(lines[i], "ev=HIT") && !tb.hit_at_ms) {
            tb.hit_at_ms = ceil_ms(time_of(lines[i])); /* the simulator's first tick past it */
        }
        if (lines[i][0] == '<' && time_of(lines[i]) > end)
            end = time_of(lines[i]);
    }
    said[0] = 0;
    robota_init(&r);
    strcat(said, drain());
    for (i = 0; i < n; i++) {
        double t;
        if (lines[i][0] == '<') {
            n_robot++;
            if (time_of(lines[i]) > latest)
                latest = time_of(lines[i]);
            continue;
        }
        t = host_time(n, i, latest);
        if (t < last)
            t = last;
        last = t;
        tick_to(ceil_ms(t), said, sizeof said);
        /* At that ms: the timers due, the frame, and the timers it started (the sim's
         * advance, receive, advance). */
        robota_tick(&r);
        feed(lines[i] + 2);
        feed("\n");
        robota_tick(&r);
        strncat(said, drain(), sizeof said - strlen(said) - 1);
    }
    tick_to(ceil_ms(end) + 2u, said, sizeof said);
    i = 0;
    for (fr = strtok_r(said, "\n", &save); fr; fr = strtok_r(NULL, "\n", &save)) {
        while (i < n && lines[i][0] != '<')
            i++;
        CHECK(i < n, "extra frame %s", fr);
        if (i >= n)
            break;
        compare_frame(lines[i] + 2, fr);
        n_compared++;
        i++;
    }
    CHECK(n_compared == n_robot, "the firmware said %d of the listing's %d robot frames",
          n_compared, n_robot);
    printf("doc session frames compared: %d\n", n_compared);
}

int main(int argc, char **argv)
{
    setvbuf(stdout, NULL, _IONBF, 0);
    if (argc < 3) {
        fprintf(stderr, "usage: test_protocol DOC_FRAMES DOC_SESSION\n");
        return 2;
    }
    test_crc();
    test_framing();
    test_memory();
    test_checks();
    test_trial_without_sid();
    test_trial_ids();
    test_trial_and_safety();
    test_telemetry();
    test_longest_frame_fits_a_1_0_host();
    test_sizes();
    test_doc_frames(argv[1]);
    test_doc_session(argv[2]);
    printf("%d checks, %d failed\n", n_checks, n_failed);
    return n_failed ? 1 : 0;
}
