/* A host board: the reference firmware as an ordinary process on a pseudo-terminal it creates
 * (or one TCP client at a time), with the simple ball physics of docs/simulator.md, seeded.
 * Usage: robota-fw [--tcp PORT] [--seed N] [--wear W] [--no-hit-sensor] [--no-maintenance]
 *                  [--serial S] [--wdog-ms MS] [--watch-stdin]
 * It prints "PTY <path>" or "TCP <port>" on stdout once it listens. SIGUSR1 presses the
 * e-stop button; SIGTERM or SIGINT stops it; --watch-stdin stops it when stdin closes (so it
 * dies with the process that started it). */
#define _XOPEN_SOURCE 700
#include "board.h"
#include "protocol.h"

#include <errno.h>
#include <fcntl.h>
#include <math.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <termios.h>
#include <time.h>
#include <unistd.h>

/* ---- Physics constants: docs/simulator.md, "The model" and robota_gui/robot/physics.py ---- */
#define SPEED_NOISE_SD 0.013
#define DEAD_ZONE 0.32
#define REACH_SPEED 0.74
#define FLIGHT_DISTANCE_M 1.0
#define BALL_SPEED_FULL_MPS 2.5
#define APEX_HEIGHT_M 0.25
#define LAUNCH_LATENCY_MS 70.0
#define RELEASE_DELAY_MS_PER_WEAR 32000.0
#define WORN_WEAR 0.025
#define ARRIVAL_JITTER_MS 70.0
#define PATH_DEV_BASE_DEG 0.4
#define PATH_DEV_DEG_PER_S 1.2
#define RACKET_HALF_WIDTH_DEG 1.0
#define HITTING_T1_DEG 0.0
#define HITTING_T2_DEG 21.27
#define RACKET_HOLD_MS 360.0
#define BALL_LINGER_MS 270.0
#define SHORT_BALL_GONE_MS 900.0 /* docs/protocol.md section 6: a short ball's window */

static struct {
    struct timespec boot;
    uint64_t rng;
    unsigned caps;
    const char *serial;
    double wear, wear_per_launch;
    /* Arm: a straight move from (from) to (to), starting at start_ms, ending at end_ms. */
    double from1, from2, to1, to2, start_ms, end_ms;
    /* The ball of the last launch. */
    bool has_ball, is_hit_done, reaches;
    double tl_ms, release_ms, flight_ms, arrival_ms, gone_ms, speed_mps, deviation_deg;
    volatile sig_atomic_t is_button_pressed, is_stopping;
} b;

/* ---- Seeded randomness (xorshift64*), Box-Muller normals -------------------------------- */

static double uniform01(void)
{
    b.rng ^= b.rng >> 12;
    b.rng ^= b.rng << 25;
    b.rng ^= b.rng >> 27;
    return ((double)((b.rng * 2685821657736338717ull) >> 11) + 0.5) / 9007199254740992.0;
}

static double normal(double sd)
{
    double u1 = uniform01(), u2 = uniform01();
    return sd * sqrt(-2.0 * log(u1)) * cos(6.283185307179586 * u2);
}

/* ---- board.h ------------------------------------------------------------------------------ */

static double now_ms_f(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)(t.tv_sec - b.boot.tv_sec) * 1000.0 + (double)(t.tv_nsec - b.boot.tv_nsec) / 1e6;
}

uint32_t board_clock_ms(void) { return (uint32_t)now_ms_f(); }
/* Session ids must differ between boots even for one seed: from the wall clock and the pid,
 * never from the ball model's generator. */
uint16_t board_entropy(void)
{
    struct timespec t;
    clock_gettime(CLOCK_REALTIME, &t);
    return (uint16_t)((uint32_t)t.tv_nsec ^ (uint32_t)t.tv_sec ^ ((uint32_t)getpid() << 3));
}
const char *board_serial(void) { return b.serial; }
unsigned board_caps(void) { return b.caps; }

void board_catapult_drive(uint16_t v_milli)
{
    double v = v_milli / 1000.0;
    double u = v * (1.0 - b.wear) + normal(SPEED_NOISE_SD);
    double flight_s;
    if (u < 0)
        u = 0;
    b.has_ball = true;
    b.is_hit_done = false;
    b.tl_ms = (double)board_clock_ms();
    b.release_ms = LAUNCH_LATENCY_MS + RELEASE_DELAY_MS_PER_WEAR * b.wear;
    b.speed_mps = u > DEAD_ZONE ? BALL_SPEED_FULL_MPS * (u - DEAD_ZONE) / (1.0 - DEAD_ZONE) : 0.0;
    b.reaches = u > REACH_SPEED;
    flight_s = b.speed_mps > 0 ? FLIGHT_DISTANCE_M / b.speed_mps : 1.0;
    b.flight_ms = flight_s * 1000.0;
    b.arrival_ms = b.tl_ms + b.release_ms + b.flight_ms + normal(ARRIVAL_JITTER_MS);
    b.deviation_deg = normal(hypot(PATH_DEV_BASE_DEG, PATH_DEV_DEG_PER_S * flight_s));
    b.gone_ms = b.reaches ? b.arrival_ms + BALL_LINGER_MS : b.tl_ms + SHORT_BALL_GONE_MS;
    /* Wear closes part of the gap to the worn state per launch, more for harder launches. */
    b.wear += (WORN_WEAR - b.wear) * (1.0 - exp(-b.wear_per_launch * v * v / WORN_WEAR));
}

void board_catapult_abort(void) { b.has_ball = false; }
void board_catapult_maintain(void) { b.wear = 0.0; }

static void arm_at(double t_ms, double *t1, double *t2)
{
    double f;
    if (t_ms <= b.start_ms) {
        f = 0.0;
    } else if (t_ms >= b.end_ms) {
        f = 1.0;
    } else {
        f = (t_ms - b.start_ms) / (b.end_ms - b.start_ms);
    }
    *t1 = b.from1 + (b.to1 - b.from1) * f;
    *t2 = b.from2 + (b.to2 - b.from2) * f;
}

void board_arm_move(int32_t t1_mdeg, int32_t t2_mdeg, uint16_t speed_dps, uint32_t start_ms)
{
    double now = now_ms_f(), start = (double)start_ms, d1, d2, far;
    /* The pose the move starts from: where the arm was at its start (a late tick's past). */
    arm_at(start < now ? start : now, &b.from1, &b.from2);
    b.to1 = t1_mdeg / 1000.0;
    b.to2 = t2_mdeg / 1000.0;
    d1 = fabs(b.to1 - b.from1);
    d2 = fabs(b.to2 - b.from2);
    far = d1 > d2 ? d1 : d2;
    b.start_ms = start;
    b.end_ms = b.start_ms + far * 1000.0 / speed_dps;
}

void board_arm_hold(void)
{
    double now = now_ms_f();
    arm_at(now, &b.from1, &b.from2);
    b.to1 = b.from1;
    b.to2 = b.from2;
    if (b.end_ms > now)
        b.start_ms = b.end_ms = now;
}

void board_arm_read(int32_t *t1_mdeg, int32_t *t2_mdeg)
{
    double t1, t2;
    arm_at(now_ms_f(), &t1, &t2);
    *t1_mdeg = (int32_t)lround(t1 * 1000.0);
    *t2_mdeg = (int32_t)lround(t2 * 1000.0);
}

bool board_arm_is_moving(void) { return now_ms_f() < b.end_ms; }

/* docs/simulator.md, step 5: the racket waits at its pose up to 360 ms for the ball, the ball
 * stays within reach 270 ms after crossing the plane, and the face must cover the path. */
bool board_hit_sensor(uint32_t *t_ms)
{
    double now = now_ms_f(), contact, offset;
    if (!b.has_ball || b.is_hit_done || !b.reaches || now < b.end_ms)
        return false;
    contact = b.end_ms > b.arrival_ms ? b.end_ms : b.arrival_ms;
    if (now < contact)
        return false;
    offset = hypot(b.to1 - HITTING_T1_DEG, b.to2 - HITTING_T2_DEG);
    if (contact - b.end_ms > RACKET_HOLD_MS || contact - b.arrival_ms > BALL_LINGER_MS ||
        fabs(offset - b.deviation_deg) > RACKET_HALF_WIDTH_DEG)
        return false;
    b.is_hit_done = true;
    *t_ms = (uint32_t)contact;
    return true;
}

bool board_ball_is_gone(void) { return !b.has_ball || now_ms_f() >= b.gone_ms; }

bool board_ball_position(int32_t *bx_mm, int32_t *by_mm)
{
    double t = now_ms_f() - b.tl_ms - b.release_ms, x, range;
    if (!b.has_ball || b.speed_mps <= 0)
        return false;
    if (t < 0)
        t = 0;
    x = b.speed_mps * t / 1000.0;
    /* A lob whose range grows with the square of its speed, apex at mid-range. */
    range = FLIGHT_DISTANCE_M * pow(b.speed_mps / (BALL_SPEED_FULL_MPS * (REACH_SPEED - DEAD_ZONE) /
                                                   (1.0 - DEAD_ZONE)),
                                    2.0);
    if (x > range)
        return false;
    *bx_mm = (int32_t)lround(x * 1000.0);
    *by_mm = (int32_t)lround(4.0 * APEX_HEIGHT_M * (x / range) * (1.0 - x / range) * 1000.0);
    return true;
}

bool board_estop_pressed(void)
{
    if (!b.is_button_pressed)
        return false;
    b.is_button_pressed = 0;
    return true;
}

/* ---- The process ------------------------------------------------------------------------- */

static void on_usr1(int sig)
{
    (void)sig;
    b.is_button_pressed = 1;
}

static void on_stop(int sig)
{
    (void)sig;
    b.is_stopping = 1;
}

static int set_nonblocking(int fd) { return fcntl(fd, F_SETFL, fcntl(fd, F_GETFL) | O_NONBLOCK); }

/* A pty master whose slave is raw (no echo, no line editing) and held open by us, so the
 * master never hangs up between two host connections. */
static int open_pty(int *slave_fd)
{
    struct termios tio;
    const char *name;
    int m = posix_openpt(O_RDWR | O_NOCTTY);
    if (m < 0 || grantpt(m) < 0 || unlockpt(m) < 0 || !(name = ptsname(m)))
        return -1;
    *slave_fd = open(name, O_RDWR | O_NOCTTY);
    if (*slave_fd < 0 || tcgetattr(*slave_fd, &tio) < 0)
        return -1;
    tio.c_iflag &= ~(tcflag_t)(IGNBRK | BRKINT | PARMRK | ISTRIP | INLCR | IGNCR | ICRNL | IXON);
    tio.c_oflag &= ~(tcflag_t)OPOST;
    tio.c_lflag &= ~(tcflag_t)(ECHO | ECHONL | ICANON | ISIG | IEXTEN);
    tio.c_cflag &= ~(tcflag_t)(CSIZE | PARENB);
    tio.c_cflag |= CS8;
    if (tcsetattr(*slave_fd, TCSANOW, &tio) < 0)
        return -1;
    printf("PTY %s\n", name);
    return m;
}

static int open_listener(int port)
{
    struct sockaddr_in a;
    socklen_t len = sizeof a;
    int one = 1, s = socket(AF_INET, SOCK_STREAM, 0);
    if (s < 0)
        return -1;
    setsockopt(s, SOL_SOCKET, SO_REUSEADDR, &one, sizeof one);
    memset(&a, 0, sizeof a);
    a.sin_family = AF_INET;
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    a.sin_port = htons((uint16_t)port);
    if (bind(s, (struct sockaddr *)&a, sizeof a) < 0 || listen(s, 1) < 0 ||
        getsockname(s, (struct sockaddr *)&a, &len) < 0)
        return -1;
    printf("TCP %d\n", ntohs(a.sin_port));
    return s;
}

/* Write what the TX ring holds until the link takes no more (non-blocking). */
static void drain_tx(int fd, robota *rb)
{
    const uint8_t *out;
    size_t k;
    while ((k = robota_tx_peek(rb, &out, 4096)) > 0) {
        ssize_t w = write(fd, out, k);
        if (w <= 0)
            break;
        robota_tx_consume(rb, (size_t)w);
    }
}

static void usage(void)
{
    fprintf(stderr, "usage: robota-fw [--tcp PORT] [--seed N] [--wear W] [--no-hit-sensor] "
                    "[--no-maintenance] [--serial S] [--wdog-ms MS] [--watch-stdin]\n");
    exit(2);
}

int main(int argc, char **argv)
{
    static robota r; /* static: its size is the firmware's RAM, not stack */
    int i, tcp_port = -1, fd, listener = -1, slave = -1;
    bool watch_stdin = false;
    long wdog_ms = ROBOTA_WDOG_MS;
    unsigned long seed = 0;
    struct sigaction sa;

    b.caps = BOARD_CAP_HIT_SENSOR | BOARD_CAP_TRIAL | BOARD_CAP_TELEMETRY | BOARD_CAP_MAINTENANCE;
    b.serial = "FW-POSIX-0001";
    b.wear_per_launch = 0.01;
    for (i = 1; i < argc; i++) {
        if (!strcmp(argv[i], "--tcp") && i + 1 < argc)
            tcp_port = atoi(argv[++i]);
        else if (!strcmp(argv[i], "--seed") && i + 1 < argc)
            seed = strtoul(argv[++i], NULL, 10);
        else if (!strcmp(argv[i], "--wear") && i + 1 < argc)
            b.wear_per_launch = atof(argv[++i]);
        else if (!strcmp(argv[i], "--serial") && i + 1 < argc)
            b.serial = argv[++i];
        else if (!strcmp(argv[i], "--no-hit-sensor"))
            b.caps &= ~(unsigned)BOARD_CAP_HIT_SENSOR;
        else if (!strcmp(argv[i], "--no-maintenance"))
            b.caps &= ~(unsigned)BOARD_CAP_MAINTENANCE;
        else if (!strcmp(argv[i], "--wdog-ms") && i + 1 < argc)
            wdog_ms = atol(argv[++i]);
        else if (!strcmp(argv[i], "--watch-stdin"))
            watch_stdin = true;
        else
            usage();
    }
    b.rng = 0x9E3779B97F4A7C15ull ^ ((uint64_t)seed * 0xBF58476D1CE4E5B9ull);
    if (!b.rng)
        b.rng = 1;
    clock_gettime(CLOCK_MONOTONIC, &b.boot);
    memset(&sa, 0, sizeof sa);
    sa.sa_handler = on_usr1;
    sigaction(SIGUSR1, &sa, NULL);
    sa.sa_handler = on_stop;
    sigaction(SIGTERM, &sa, NULL);
    sigaction(SIGINT, &sa, NULL);
    signal(SIGPIPE, SIG_IGN);

    if (tcp_port >= 0) {
        listener = open_listener(tcp_port);
        fd = -1;
        if (listener < 0) {
            perror("robota-fw: listen");
            return 1;
        }
    } else {
        fd = open_pty(&slave);
        if (fd < 0) {
            perror("robota-fw: pty");
            return 1;
        }
        set_nonblocking(fd);
    }
    fflush(stdout);
    robota_init(&r);
    /* A longer watchdog for hosts that cannot promise a keep-alive every 250 ms (a test run
     * on an overloaded machine); the handshake reports it. */
    if (wdog_ms > 0 && wdog_ms <= 60000)
        r.wdog_ms = (uint16_t)wdog_ms;

    while (!b.is_stopping) {
        struct pollfd p[2];
        int n = 0, stdin_at = -1;
        uint8_t buf[4096]; /* a whole pty buffer per wake-up: a late loop catches up at once */
        if (fd >= 0) {
            p[n].fd = fd;
            p[n].events = POLLIN | (r.tx_len ? POLLOUT : 0);
            n++;
        } else {
            p[n].fd = listener;
            p[n].events = POLLIN;
            n++;
        }
        if (watch_stdin) {
            stdin_at = n;
            p[n].fd = 0;
            p[n].events = POLLIN;
            n++;
        }
        /* 1 ms: the tick rate that holds a scripted strike onset within +-1 ms. */
        if (poll(p, (nfds_t)n, 1) < 0 && errno != EINTR)
            break;
        if (stdin_at >= 0 && (p[stdin_at].revents & (POLLIN | POLLHUP))) {
            ssize_t got = read(0, buf, sizeof buf);
            if (got <= 0)
                break;
        }
        if (fd < 0 && (p[0].revents & POLLIN)) {
            fd = accept(listener, NULL, NULL);
            if (fd >= 0) {
                /* Replies are small frames: without this, Nagle's algorithm holds one back
                 * until the host's delayed ACK (40 ms), far past the 20 ms reply bound. */
                int one = 1;
                setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
                set_nonblocking(fd);
            }
        }
        if (fd >= 0) {
            ssize_t got = read(fd, buf, sizeof buf);
            if (got > 0) {
                /* A UART delivers commands a byte at a time and the TX interrupt drains
                 * replies meanwhile; a whole pty buffer of commands at once would otherwise
                 * answer more than the TX ring holds before a byte of it is written. */
                size_t at = 0;
                while (at < (size_t)got) {
                    size_t part = (size_t)got - at < 128 ? (size_t)got - at : 128;
                    robota_feed(&r, buf + at, part);
                    at += part;
                    drain_tx(fd, &r);
                }
            } else if (listener >= 0 && (got == 0 || (errno != EAGAIN && errno != EWOULDBLOCK))) {
                close(fd); /* the TCP client left: wait for the next one */
                fd = -1;
            }
        }
        robota_tick(&r);
        if (fd >= 0)
            drain_tx(fd, &r);
        if (fd < 0)
            r.tx_len = 0; /* nobody to send to: nothing queues up for the next client */
    }
    if (slave >= 0)
        close(slave);
    return 0;
}
