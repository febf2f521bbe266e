/* The robot side of the Robota serial protocol 1.2, written from docs/protocol.md alone.
 * Section numbers below are that document's. Fixed memory: everything lives in `robota`. */
#include "protocol.h"

#include "board.h"

#include <string.h>

/* ---- CRC-16/CCITT-FALSE (section 2) ---------------------------------------------------- */

uint16_t robota_crc16(const uint8_t *data, size_t n)
{
    uint16_t crc = 0xFFFFu;
    size_t i;
    for (i = 0; i < n; i++) {
        int b;
        crc ^= (uint16_t)((uint16_t)data[i] << 8);
        for (b = 0; b < 8; b++)
            crc = (crc & 0x8000u) ? (uint16_t)((crc << 1) ^ 0x1021u) : (uint16_t)(crc << 1);
    }
    return crc;
}

static uint32_t fnv1a(const char *s, size_t n)
{
    uint32_t h = 2166136261u;
    size_t i;
    for (i = 0; i < n; i++) {
        h ^= (uint8_t)s[i];
        h *= 16777619u;
    }
    return h;
}

/* ---- Output: the TX ring and the frame builder ------------------------------------------ */

/* Section 1: telemetry may be dropped when the host does not read; replies and events only
 * when there is no room left at all. Both are counted. */
static bool tx_put(robota *r, const char *s, size_t n)
{
    size_t i;
    if (n > (size_t)(ROBOTA_TX_BUF - r->tx_len)) {
        r->n_tx_dropped++;
        return false;
    }
    for (i = 0; i < n; i++)
        r->tx[(r->tx_head + r->tx_len + i) % ROBOTA_TX_BUF] = (uint8_t)s[i];
    r->tx_len = (uint16_t)(r->tx_len + n);
    return true;
}

size_t robota_tx_peek(const robota *r, const uint8_t **data, size_t max)
{
    size_t n = r->tx_len;
    size_t to_end = (size_t)ROBOTA_TX_BUF - r->tx_head;
    if (n > to_end)
        n = to_end;
    if (n > max)
        n = max;
    *data = &r->tx[r->tx_head];
    return n;
}

void robota_tx_consume(robota *r, size_t n)
{
    if (n > r->tx_len)
        n = r->tx_len;
    r->tx_head = (uint16_t)((r->tx_head + n) % ROBOTA_TX_BUF);
    r->tx_len = (uint16_t)(r->tx_len - n);
}

static void out_char(robota *r, char c)
{
    /* Room for "*XXXX\n" is kept so a frame is always closed. */
    if (r->out_len + 6 < ROBOTA_OUT_MAX)
        r->out[r->out_len++] = c;
    else
        r->out_overflow = true;
}

static void out_str(robota *r, const char *s)
{
    while (*s)
        out_char(r, *s++);
}

static void out_u32(robota *r, uint32_t v)
{
    char digits[10];
    int n = 0;
    do {
        digits[n++] = (char)('0' + v % 10u);
        v /= 10u;
    } while (v);
    while (n)
        out_char(r, digits[--n]);
}

/* A value in thousandths printed with `decimals` (2 or 3) decimals: the number formats of
 * section 2 (3 decimals for v, dt, angles, times; 2 for the angle ranges). */
static void out_milli(robota *r, int32_t milli, int decimals)
{
    uint32_t a;
    uint32_t frac;
    if (milli < 0) {
        out_char(r, '-');
        a = (uint32_t)(-(milli + 1)) + 1u;
    } else {
        a = (uint32_t)milli;
    }
    out_u32(r, a / 1000u);
    out_char(r, '.');
    frac = a % 1000u;
    out_char(r, (char)('0' + frac / 100u));
    out_char(r, (char)('0' + (frac / 10u) % 10u));
    if (decimals == 3)
        out_char(r, (char)('0' + frac % 10u));
}

static void out_ms(robota *r, uint32_t ms)
{
    out_u32(r, ms);
    out_str(r, ".000");
}

static void out_key(robota *r, const char *key)
{
    out_char(r, ' ');
    out_str(r, key);
    out_char(r, '=');
}

static void out_begin(robota *r, uint16_t seq)
{
    r->out_len = 0;
    r->out_overflow = false;
    out_char(r, '$');
    out_u32(r, seq);
    out_char(r, ' ');
}

#ifdef FAULT_LOWERCASE_HEX
static const char HEX[] = "0123456789abcdef";
#else
static const char HEX[] = "0123456789ABCDEF";
#endif

/* Close the frame: CRC over the bytes between `$` and `*`. */
static void out_end(robota *r)
{
    uint16_t crc = robota_crc16((const uint8_t *)r->out + 1, (size_t)r->out_len - 1u);
    r->out[r->out_len++] = '*';
    r->out[r->out_len++] = HEX[(crc >> 12) & 0xF];
    r->out[r->out_len++] = HEX[(crc >> 8) & 0xF];
    r->out[r->out_len++] = HEX[(crc >> 4) & 0xF];
    r->out[r->out_len++] = HEX[crc & 0xF];
    r->out[r->out_len++] = '\n';
}

static void evt_begin(robota *r, const char *ev)
{
    /* Section 6: one counter for TEL and EVT, +1 per frame even when one is dropped, so the
     * host can count the gap. */
    out_begin(r, r->unsolicited_seq++);
    out_str(r, "EVT ev=");
    out_str(r, ev);
}

static void send_out(robota *r)
{
    out_end(r);
    tx_put(r, r->out, r->out_len);
}

/* ---- Parsed frame ----------------------------------------------------------------------- */

typedef struct {
    uint16_t seq;
    const char *body; /* after "seq ", up to `*` */
    uint16_t body_len;
    const char *verb;
    uint8_t verb_len;
    const char *fields; /* from the first space after the verb, up to `*` */
    uint16_t fields_len;
} frame;

static bool is_upper(char c) { return c >= 'A' && c <= 'Z'; }
static bool is_lower(char c) { return c >= 'a' && c <= 'z'; }
static bool is_digit(char c) { return c >= '0' && c <= '9'; }
static bool is_hex_upper(char c) { return is_digit(c) || (c >= 'A' && c <= 'F'); }
static bool is_value_char(char c) { return c >= '!' && c <= '~' && c != '$' && c != '*' && c != '='; }
static int hex_value(char c) { return is_digit(c) ? c - '0' : c - 'A' + 10; }

static bool same_key(const char *a, size_t an, const char *b, size_t bn)
{
    return an == bn && memcmp(a, b, an) == 0;
}

/* Whether the fields from `p` up to `end` (both already checked) hold the key `k`. */
static bool has_key_before(const char *p, const char *end, const char *k, size_t kn)
{
    while (p < end) {
        const char *k0 = p + 1, *k1 = k0;
        while (*k1 != '=')
            k1++;
        if (same_key(k0, (size_t)(k1 - k0), k, kn))
            return true;
        p = k1;
        while (p < end && *p != ' ')
            p++;
    }
    return false;
}

/* Grammar and check of section 2 on `len` bytes from `$` (the `\n` and a `\r` removed). */
static bool parse_frame(const char *s, size_t len, frame *f)
{
    size_t star, i, n;
    uint32_t seq = 0;
    uint16_t crc;
    if (len < 8 || s[0] != '$')
        return false;
    star = len - 5;
    if (s[star] != '*')
        return false;
    for (i = star + 1; i < len; i++) {
        if (!is_hex_upper(s[i]))
            return false; /* lower-case hex refused: a flipped case bit would pass the CRC */
    }
    crc = (uint16_t)((hex_value(s[star + 1]) << 12) | (hex_value(s[star + 2]) << 8) |
                     (hex_value(s[star + 3]) << 4) | hex_value(s[star + 4]));
    if (robota_crc16((const uint8_t *)s + 1, star - 1) != crc)
        return false;
    i = 1;
    for (n = 0; i < star && is_digit(s[i]); i++, n++)
        seq = seq * 10u + (uint32_t)(s[i] - '0');
    if (n < 1 || n > 5 || seq > 65535u || i >= star || s[i] != ' ')
        return false;
    f->seq = (uint16_t)seq;
    i++;
    f->body = s + i;
    f->body_len = (uint16_t)(star - i);
    f->verb = s + i;
    if (i >= star || !is_upper(s[i]))
        return false;
    for (n = 0; i < star && (is_upper(s[i]) || s[i] == '_'); i++, n++) {
    }
    if (n > 12)
        return false;
    f->verb_len = (uint8_t)n;
    f->fields = s + i;
    f->fields_len = (uint16_t)(star - i);
    while (i < star) {
        size_t key, key_len, vlen;
        if (s[i] != ' ')
            return false;
        i++;
        key = i;
        if (i >= star || !is_lower(s[i]))
            return false;
        for (; i < star && (is_lower(s[i]) || is_digit(s[i]) || s[i] == '_'); i++) {
        }
        key_len = i - key;
        if (key_len > 12 || i >= star || s[i] != '=')
            return false;
        i++;
        for (vlen = 0; i < star && is_value_char(s[i]); i++, vlen++) {
        }
        if (vlen < 1 || vlen > 64)
            return false;
        /* A key appears at most once: compare with the keys before it. */
        if (has_key_before(f->fields, s + key - 1, s + key, key_len))
            return false;
    }
    return true;
}

/* The value of `key` in the frame, or NULL. */
static const char *field(const frame *f, const char *key, size_t *vlen)
{
    size_t klen = strlen(key);
    const char *p = f->fields;
    const char *end = f->fields + f->fields_len;
    while (p < end) {
        const char *k = p + 1, *e = k, *v;
        while (*e != '=')
            e++;
        v = e + 1;
        p = v;
        while (p < end && *p != ' ')
            p++;
        if ((size_t)(e - k) == klen && memcmp(k, key, klen) == 0) {
            *vlen = (size_t)(p - v);
            return v;
        }
    }
    return NULL;
}

/* `number` of section 2 in millionths (any number of decimals accepted; digits past the 6th
 * are ignored, which never moves a value across a range limit given in thousandths). */
static bool parse_number(const char *v, size_t n, int64_t *micro)
{
    size_t i = 0, int_digits = 0, frac_digits = 0;
    int64_t x = 0;
    bool neg = false, is_big = false;
    if (n && v[0] == '-') {
        neg = true;
        i = 1;
    }
    for (; i < n && is_digit(v[i]); i++, int_digits++) {
        if (x < 1000000000000LL)
            x = x * 10 + (v[i] - '0');
        else
            is_big = true;
    }
    if (int_digits == 0)
        return false;
    x *= 1000000;
    if (i < n) {
        int64_t scale = 100000;
        if (v[i] != '.')
            return false;
        for (i++; i < n && is_digit(v[i]); i++, frac_digits++) {
            x += (v[i] - '0') * scale;
            scale /= 10;
        }
        if (frac_digits == 0 || i != n)
            return false;
    }
    if (is_big)
        x = 1000000000000000000LL; /* a number, far outside every range */
    *micro = neg ? -x : x;
    return true;
}

static int32_t micro_to_milli(int64_t micro)
{
    int64_t m = micro >= 0 ? (micro + 500) / 1000 : -((-micro + 500) / 1000);
    if (m > 2000000000LL)
        m = 2000000000LL;
    if (m < -2000000000LL)
        m = -2000000000LL;
    return (int32_t)m;
}

typedef enum { NUM_OK, NUM_MISSING, NUM_BAD } num_status;

static num_status number_field(const frame *f, const char *key, int64_t *micro)
{
    size_t n;
    const char *v = field(f, key, &n);
    if (!v)
        return NUM_MISSING;
    return parse_number(v, n, micro) ? NUM_OK : NUM_BAD;
}

/* An integer field (no sign, no decimals), `*out` up to 4294967295. */
static num_status integer_field(const frame *f, const char *key, uint32_t *out)
{
    size_t n, i;
    uint64_t x = 0;
    const char *v = field(f, key, &n);
    if (!v)
        return NUM_MISSING;
    if (n > 10)
        return NUM_BAD;
    for (i = 0; i < n; i++) {
        if (!is_digit(v[i]))
            return NUM_BAD;
        x = x * 10u + (uint64_t)(v[i] - '0');
    }
    if (x > 0xFFFFFFFFull)
        return NUM_BAD;
    *out = (uint32_t)x;
    return NUM_OK;
}

/* ---- Reply memory (section 4) ------------------------------------------------------------ */

static void memory_key(const frame *f, robota_memory_slot *slot)
{
    slot->seq = f->seq;
    slot->body_len = f->body_len;
    slot->body_hash = fnv1a(f->body, f->body_len);
    slot->body_crc = robota_crc16((const uint8_t *)f->body, f->body_len);
}

static bool memory_match(const robota_memory_slot *a, const robota_memory_slot *b)
{
    return a->seq == b->seq && a->body_len == b->body_len && a->body_hash == b->body_hash &&
           a->body_crc == b->body_crc;
}

static void memory_clear(robota *r)
{
    memset(r->memory, 0, sizeof r->memory);
    r->memory_next = 0;
    r->pool_next = 0;
    r->has_hello = false;
}

static void memory_store(robota *r, const robota_memory_slot *key)
{
    uint16_t len = r->out_len, off;
    int i;
    if ((uint32_t)r->pool_next + len > ROBOTA_MEMORY_POOL)
        r->pool_next = 0;
    off = r->pool_next;
    /* The pool is a ring: forget the replies the new one overwrites (always the oldest). */
    for (i = 0; i < ROBOTA_MEMORY_SLOTS; i++) {
        robota_memory_slot *s = &r->memory[i];
        if (s->reply_len && s->reply_off < off + len && off < s->reply_off + s->reply_len)
            s->reply_len = 0;
    }
    memcpy(r->pool + off, r->out, len);
    r->pool_next = (uint16_t)(off + len);
    r->memory[r->memory_next] = *key;
    r->memory[r->memory_next].reply_off = off;
    r->memory[r->memory_next].reply_len = len;
    r->memory_next = (uint8_t)((r->memory_next + 1) % ROBOTA_MEMORY_SLOTS);
}

static const robota_memory_slot *memory_find(const robota *r, const robota_memory_slot *key)
{
    int i;
    for (i = 0; i < ROBOTA_MEMORY_SLOTS; i++) {
        const robota_memory_slot *s = &r->memory[i];
        if (s->reply_len && memory_match(s, key))
            return s;
    }
    return NULL;
}

/* ---- Replies ------------------------------------------------------------------------------ */

typedef struct {
    uint16_t seq;
    const char *verb;
    uint8_t verb_len;
    robota_memory_slot key;
} request;

static void reply_verb(robota *r, const request *q)
{
    uint8_t i;
    for (i = 0; i < q->verb_len; i++)
        out_char(r, q->verb[i]);
}

static void ack_begin(robota *r, const request *q)
{
    out_begin(r, q->seq);
    out_str(r, "ACK cmd=");
    reply_verb(r, q);
}

static void err_begin(robota *r, const request *q, const char *code)
{
    out_begin(r, q->seq);
    out_str(r, "ERR cmd=");
    reply_verb(r, q);
    out_str(r, " code=");
    out_str(r, code);
}

/* Close, send and remember the reply being built. */
static void reply_end(robota *r, const request *q)
{
    out_end(r);
    tx_put(r, r->out, r->out_len);
    memory_store(r, &q->key);
}

static void err(robota *r, const request *q, const char *code)
{
    err_begin(r, q, code);
    reply_end(r, q);
}

static void err_busy(robota *r, const request *q, uint32_t retry_ms)
{
    err_begin(r, q, "BUSY");
    out_key(r, "retry");
    out_u32(r, retry_ms);
    reply_end(r, q);
}

/* ---- State, telemetry, trials -------------------------------------------------------------- */

static const char *const LA_NAMES[] = {"idle", "launching", "returning"};
static const char *const SA_NAMES[] = {"idle", "tracking", "striking", "stopped"};
static const char *const OUT_NAMES[] = {"hit", "miss", "aborted", "unknown"};
static const char *const WHY_NAMES[] = {"", "estop", "watchdog"};

/* The fields of TEL (and of the STATE ACK). */
static void out_state(robota *r)
{
    int32_t t1, t2, bx, by;
    board_arm_read(&t1, &t2);
    out_key(r, "t");
    out_ms(r, r->now_ms);
    out_key(r, "t1");
    out_milli(r, t1, 3);
    out_key(r, "t2");
    out_milli(r, t2, 3);
    out_key(r, "la");
    out_str(r, LA_NAMES[r->la]);
    out_key(r, "sa");
    out_str(r, SA_NAMES[r->sa]);
    out_key(r, "es");
    out_char(r, r->is_estop_latched ? '1' : '0');
    out_key(r, "tr");
    out_char(r, r->has_trial ? '1' : '0');
    if (r->has_trial && board_ball_position(&bx, &by)) {
        out_key(r, "bx");
        out_milli(r, bx, 3);
        out_key(r, "by");
        out_milli(r, by, 3);
    }
}

static void send_tel(robota *r)
{
    out_begin(r, r->unsolicited_seq++);
    out_str(r, "TEL");
    out_state(r);
    send_out(r);
}

/* `out v dt t1 t2 tl ts [why]`: a record after its id. */
static void out_outcome(robota *r, const robota_trial *t)
{
    out_key(r, "out");
    out_str(r, OUT_NAMES[t->out]);
    out_key(r, "v");
    out_milli(r, t->v_milli, 3);
    out_key(r, "dt");
    if (t->has_strike)
        out_ms(r, t->ts_ms - t->tl_ms);
    else
        out_char(r, '-');
    out_key(r, "t1");
    out_milli(r, t->t1_mdeg, 3);
    out_key(r, "t2");
    out_milli(r, t->t2_mdeg, 3);
    out_key(r, "tl");
    out_ms(r, t->tl_ms);
    out_key(r, "ts");
    if (t->has_strike)
        out_ms(r, t->ts_ms);
    else
        out_char(r, '-');
    if (t->out == OUT_ABORTED) {
        out_key(r, "why");
        out_str(r, WHY_NAMES[t->why]);
    }
}

/* `id out v dt t1 t2 tl ts [why]`: TRIAL_DONE's fields and RESULT's. */
static void out_record(robota *r, const robota_trial *t)
{
    out_key(r, "id");
    out_u32(r, t->id);
    out_outcome(r, t);
}

static void finish_trial(robota *r, robota_outcome out, robota_why why, uint32_t t_ms)
{
    robota_trial *t = &r->trial;
    t->out = (uint8_t)out;
    t->why = (uint8_t)why;
    evt_begin(r, "TRIAL_DONE");
    out_key(r, "t");
    out_ms(r, t_ms);
    out_record(r, t);
    send_out(r);
    if (t->id != 0) {
        r->results[r->results_next] = *t;
        r->results_next = (uint8_t)((r->results_next + 1) % ROBOTA_RESULTS);
        if (r->n_results < ROBOTA_RESULTS)
            r->n_results++;
    }
    r->has_trial = false;
    r->is_strike_scheduled = false;
    r->trial_owns_arm = false;
}

static void abort_trial(robota *r, robota_why why)
{
    if (r->has_trial)
        finish_trial(r, OUT_ABORTED, why, r->now_ms);
}

static void decide(robota *r, robota_outcome out, uint32_t t_ms)
{
    /* Section 6, frame order of a decided outcome: the extra TEL, HIT or MISS, TRIAL_DONE. */
    if (r->tel_hz)
        send_tel(r);
    if (out == OUT_HIT || out == OUT_MISS) {
        evt_begin(r, out == OUT_HIT ? "HIT" : "MISS");
        out_key(r, "id");
        out_u32(r, r->trial.id);
        out_key(r, "t");
        out_ms(r, t_ms);
        send_out(r);
    }
    finish_trial(r, out, WHY_NONE, t_ms);
}

static void do_launch(robota *r, uint32_t id, uint16_t v_milli)
{
    robota_trial *t = &r->trial;
    int32_t t1, t2;
    board_arm_read(&t1, &t2);
    board_catapult_drive(v_milli);
    r->la = LA_LAUNCHING;
    r->la_until_ms = r->now_ms + ROBOTA_LAUNCH_SWING_MS;
    memset(t, 0, sizeof *t);
    t->id = id;
    t->v_milli = v_milli;
    t->tl_ms = r->now_ms;
    t->t1_mdeg = t1; /* the pose at the launch, until a strike says otherwise */
    t->t2_mdeg = t2;
    r->has_trial = true;
    if (id != 0) {
        r->launch_ids[r->launch_ids_next] = id;
        r->launch_ids_next = (uint16_t)((r->launch_ids_next + 1u) % ROBOTA_LAUNCH_IDS);
        if (r->n_launch_ids < ROBOTA_LAUNCH_IDS)
            r->n_launch_ids++;
    }
    evt_begin(r, "LAUNCHED");
    out_key(r, "id");
    out_u32(r, id);
    out_key(r, "v");
    out_milli(r, v_milli, 3);
    out_key(r, "t");
    out_ms(r, r->now_ms);
    send_out(r);
}

/* A swing whose onset is `onset_ms`: now, or the scheduled instant of a TRIAL's strike, which
 * the board starts from that instant even when this tick came late (section 10: the onset is
 * dt after the launch on the robot clock, +-1 ms). The joints move 20 ms after the onset. */
static void do_strike(robota *r, int32_t t1, int32_t t2, uint32_t onset_ms)
{
    bool is_launch_strike = r->has_trial && !r->trial.has_strike;
    board_arm_move(t1, t2, ROBOTA_SSPD_DPS, onset_ms + ROBOTA_DRIVE_LATENCY_MS);
    r->sa = SA_STRIKING;
    r->target_t1_mdeg = t1;
    r->target_t2_mdeg = t2;
    evt_begin(r, "STRIKE_STARTED");
    out_key(r, "t");
    out_ms(r, onset_ms);
    out_key(r, "t1");
    out_milli(r, t1, 3);
    out_key(r, "t2");
    out_milli(r, t2, 3);
    if (is_launch_strike) {
        /* Section 5, "Which strike counts": the first swing after the launch. */
        r->trial.has_strike = 1;
        r->trial.ts_ms = onset_ms;
        r->trial.t1_mdeg = t1;
        r->trial.t2_mdeg = t2;
        out_key(r, "id");
        out_u32(r, r->trial.id);
        out_key(r, "dt");
        out_ms(r, onset_ms - r->trial.tl_ms);
    }
    send_out(r);
}

static void do_estop(robota *r, const char *why)
{
    if (r->is_estop_latched)
        return; /* section 8: no second EVT ESTOP */
    r->is_estop_latched = true;
    board_arm_hold();
    r->sa = SA_STOPPED;
    if (r->la == LA_LAUNCHING) {
        board_catapult_abort();
        r->la = LA_RETURNING;
        r->la_until_ms = r->now_ms + ROBOTA_LAUNCH_RETURN_MS;
    }
    evt_begin(r, "ESTOP");
    out_key(r, "why");
    out_str(r, why);
    out_key(r, "t");
    out_ms(r, r->now_ms);
    send_out(r);
    abort_trial(r, WHY_ESTOP);
    r->is_strike_scheduled = false;
    r->trial_owns_arm = false;
}

/* ---- Commands (section 5) ------------------------------------------------------------------- */

typedef void (*handler)(robota *r, const frame *f, const request *q);

static bool in_theta(int64_t micro)
{
    return micro >= (int64_t)ROBOTA_THETA_MIN_MDEG * 1000 &&
           micro <= (int64_t)ROBOTA_THETA_MAX_MDEG * 1000;
}

/* The ms until the launch arm is at rest and the ball's outcome decided, for BUSY's `retry`.
 * A ball's outcome has no known deadline, so the estimate is the shortest a miss can take. */
static uint32_t launch_retry_ms(const robota *r)
{
    uint32_t until = r->now_ms;
    if (r->la == LA_LAUNCHING)
        until = r->la_until_ms + ROBOTA_LAUNCH_RETURN_MS;
    else if (r->la == LA_RETURNING)
        until = r->la_until_ms;
    if (r->has_trial && r->trial.tl_ms + 900u > until)
        until = r->trial.tl_ms + 900u;
    return until > r->now_ms ? until - r->now_ms : 1u;
}

static bool arm_is_busy(const robota *r)
{
    return r->sa == SA_STRIKING || r->trial_owns_arm;
}

static uint32_t arm_retry_ms(const robota *r)
{
    if (r->is_strike_scheduled) {
        uint32_t wait = r->strike_at_ms > r->now_ms ? r->strike_at_ms - r->now_ms : 0u;
        return wait + ROBOTA_DRIVE_LATENCY_MS + 300u; /* a swing across the range is < 300 ms */
    }
    return 0u; /* the arm's remaining travel is the board's to know */
}

static bool session_ok(robota *r, const frame *f, const request *q, bool is_sid_required)
{
    uint32_t sid;
    num_status st;
    if (r->sid == 0) {
        err(r, q, "NO_SESSION");
        return false;
    }
    st = integer_field(f, "sid", &sid);
    if (st == NUM_MISSING) {
        if (is_sid_required) {
            err(r, q, "BAD_ARG");
            return false;
        }
        return true;
    }
    if (st != NUM_OK || sid != r->sid) {
        err(r, q, "NO_SESSION");
        return false;
    }
    return true;
}

static bool session_open(robota *r, const request *q)
{
    if (r->sid == 0) {
        err(r, q, "NO_SESSION");
        return false;
    }
    return true;
}

static void cmd_hello(robota *r, const frame *f, const request *q)
{
    size_t n, i, major_digits = 0;
    uint32_t major = 0;
    const char *proto = field(f, "proto", &n);
    unsigned caps = board_caps();
    bool first = true;
    for (i = 0; proto && i < n && is_digit(proto[i]); i++, major_digits++)
        major = major * 10u + (uint32_t)(proto[i] - '0');
    if (!proto || major_digits == 0 || major_digits > 4 || (i < n && proto[i] != '.')) {
        err(r, q, "BAD_ARG");
        return;
    }
    if (major != ROBOTA_PROTO_MAJOR) {
        err_begin(r, q, "VERSION");
        out_key(r, "proto");
        out_str(r, ROBOTA_PROTO);
        reply_end(r, q);
        return;
    }
    /* A 1.0 host counts its trial ids from 1 on every connection: its ids name launches of
     * its own session only (section 13, compatibility). */
    if (n == 3 && memcmp(proto, "1.0", 3) == 0)
        r->n_launch_ids = 0;
    r->sid = r->next_sid;
    r->next_sid = (uint16_t)(r->next_sid + 1u);
    if (r->next_sid == 0)
        r->next_sid = 1;
    r->tel_hz = 0;
    r->is_watchdog_armed = true;
    ack_begin(r, q);
    out_key(r, "sid");
    out_u32(r, r->sid);
    out_str(r, " model=Robota");
    out_key(r, "serial");
    {
        /* At most 16 characters: every frame then stays within the 250 bytes a 1.0 host
         * accepts (section 2), the HELLO ACK included, so no frame depends on the version. */
        const char *serial = board_serial();
        for (i = 0; i < 16 && serial[i]; i++)
            out_char(r, serial[i]);
    }
    out_str(r, " fw=" ROBOTA_FW_VERSION " proto=" ROBOTA_PROTO " v=0.000:1.000");
    out_key(r, "t1");
    out_milli(r, ROBOTA_THETA_MIN_MDEG, 2);
    out_char(r, ':');
    out_milli(r, ROBOTA_THETA_MAX_MDEG, 2);
    out_key(r, "t2");
    out_milli(r, ROBOTA_THETA_MIN_MDEG, 2);
    out_char(r, ':');
    out_milli(r, ROBOTA_THETA_MAX_MDEG, 2);
    out_key(r, "dtmax");
    out_u32(r, ROBOTA_DTMAX_MS);
    out_key(r, "caps");
    {
        static const char *const NAMES[] = {"hit_sensor", "trial", "telemetry", "maintenance"};
        for (i = 0; i < 4; i++) {
            if (caps & (1u << i)) {
                if (!first)
                    out_char(r, ',');
                out_str(r, NAMES[i]);
                first = false;
            }
        }
        if (first)
            out_char(r, '-');
    }
    out_key(r, "wdog");
    out_u32(r, r->wdog_ms);
    out_key(r, "telmax");
    out_u32(r, ROBOTA_TELMAX_HZ);
    out_key(r, "sspd");
    out_u32(r, ROBOTA_SSPD_DPS);
    out_key(r, "t");
    out_ms(r, r->now_ms);
    out_end(r);
    tx_put(r, r->out, r->out_len);
    /* Kept apart from the memory so its retry is answered however many replies followed. */
    r->has_hello = true;
    r->hello = q->key;
    r->hello.reply_len = r->out_len;
    memcpy(r->hello_reply, r->out, r->out_len);
}

static void cmd_ping(robota *r, const frame *f, const request *q)
{
    (void)f;
    ack_begin(r, q);
    out_key(r, "t");
    out_ms(r, r->now_ms);
    reply_end(r, q);
}

static void cmd_state(robota *r, const frame *f, const request *q)
{
    (void)f;
    ack_begin(r, q);
    out_state(r);
    reply_end(r, q);
}

static void cmd_telem(robota *r, const frame *f, const request *q)
{
    uint32_t hz;
    if (!session_open(r, q))
        return;
    if (integer_field(f, "hz", &hz) != NUM_OK) {
        err(r, q, "BAD_ARG");
        return;
    }
    if (hz > ROBOTA_TELMAX_HZ)
        hz = ROBOTA_TELMAX_HZ;
    r->tel_hz = (uint16_t)hz;
    r->tel_start_ms = r->now_ms;
    r->tel_k = 0;
    ack_begin(r, q);
    out_key(r, "hz");
    out_u32(r, hz);
    reply_end(r, q);
}

static void track_to(robota *r, int32_t t1, int32_t t2)
{
    board_arm_move(t1, t2, ROBOTA_TRACK_DPS, r->now_ms);
    r->sa = SA_TRACKING;
    r->target_t1_mdeg = t1;
    r->target_t2_mdeg = t2;
}

static void cmd_home(robota *r, const frame *f, const request *q)
{
    (void)f;
    if (!session_open(r, q))
        return;
    if (r->is_estop_latched) {
        err(r, q, "ESTOP");
        return;
    }
    if (arm_is_busy(r)) {
        err_busy(r, q, arm_retry_ms(r));
        return;
    }
    track_to(r, 0, 0);
    ack_begin(r, q);
    out_str(r, " t1=0.000 t2=0.000");
    reply_end(r, q);
}

/* SET and STRIKE: the checks after the session, in the order of section 5. */
static bool angles_ok(robota *r, const frame *f, const request *q, int32_t *t1, int32_t *t2)
{
    int64_t a, b;
    if (number_field(f, "t1", &a) != NUM_OK || number_field(f, "t2", &b) != NUM_OK) {
        err(r, q, "BAD_ARG");
        return false;
    }
    if (r->is_estop_latched) {
        err(r, q, "ESTOP");
        return false;
    }
    if (!in_theta(a) || !in_theta(b)) {
        err(r, q, "RANGE");
        return false;
    }
    if (arm_is_busy(r)) {
        err_busy(r, q, arm_retry_ms(r));
        return false;
    }
    *t1 = micro_to_milli(a);
    *t2 = micro_to_milli(b);
    return true;
}

static void cmd_set(robota *r, const frame *f, const request *q)
{
    int32_t t1, t2;
    if (!session_open(r, q) || !angles_ok(r, f, q, &t1, &t2))
        return;
    track_to(r, t1, t2);
    ack_begin(r, q);
    out_key(r, "t1");
    out_milli(r, t1, 3);
    out_key(r, "t2");
    out_milli(r, t2, 3);
    reply_end(r, q);
}

static void cmd_stop(robota *r, const frame *f, const request *q)
{
    int32_t t1, t2;
    (void)f;
    if (!session_open(r, q))
        return;
    board_arm_hold();
    /* A scripted strike not yet started is cancelled too: STOP means the arm stays put. */
    r->is_strike_scheduled = false;
    r->trial_owns_arm = false;
    if (r->sa != SA_STOPPED)
        r->sa = SA_IDLE;
    board_arm_read(&t1, &t2);
    ack_begin(r, q);
    out_key(r, "t1");
    out_milli(r, t1, 3);
    out_key(r, "t2");
    out_milli(r, t2, 3);
    reply_end(r, q);
}

static void cmd_strike(robota *r, const frame *f, const request *q)
{
    int32_t t1, t2;
    if (!session_open(r, q) || !angles_ok(r, f, q, &t1, &t2))
        return;
    do_strike(r, t1, t2, r->now_ms);
    ack_begin(r, q);
    out_key(r, "t1");
    out_milli(r, t1, 3);
    out_key(r, "t2");
    out_milli(r, t2, 3);
    out_key(r, "t");
    out_ms(r, r->now_ms);
    reply_end(r, q);
}

static bool launch_id_ok(const frame *f, bool is_required, uint32_t *id)
{
    num_status st = integer_field(f, "id", id);
    if (st == NUM_MISSING) {
        *id = 0;
        return !is_required;
    }
    return st == NUM_OK && *id <= 999999999u && (!is_required || *id > 0);
}

/* The record of trial `id`, newest first, or NULL. */
static const robota_trial *find_result(const robota *r, uint32_t id)
{
    int i;
    for (i = 1; i <= r->n_results; i++) {
        const robota_trial *t =
            &r->results[(r->results_next + ROBOTA_RESULTS - i) % ROBOTA_RESULTS];
        if (t->id == id)
            return t;
    }
    return NULL;
}

static bool launch_id_known(const robota *r, uint32_t id)
{
    uint16_t i;
    for (i = 1; i <= r->n_launch_ids; i++) {
        uint16_t k = (uint16_t)((r->launch_ids_next + ROBOTA_LAUNCH_IDS - i) % ROBOTA_LAUNCH_IDS);
        if (r->launch_ids[k] == id)
            return true;
    }
    return false;
}

/* Section 4, "Trial ids": a LAUNCH or TRIAL whose id launched in this boot does nothing; it is
 * answered with the trial's state (its launch time as `t`), or REPEATED once the record is
 * gone. Checked after NO_SESSION and BAD_ARG, before ESTOP, RANGE and BUSY. */
static bool answered_as_repeated(robota *r, const request *q, uint32_t id)
{
    const robota_trial *t;
    if (id == 0 || !launch_id_known(r, id))
        return false;
    if (r->has_trial && r->trial.id == id) {
        ack_begin(r, q);
        out_key(r, "id");
        out_u32(r, id);
        out_key(r, "t");
        out_ms(r, r->trial.tl_ms);
        out_str(r, " state=pending");
        reply_end(r, q);
        return true;
    }
    t = find_result(r, id);
    if (!t) {
        err_begin(r, q, "REPEATED");
        out_key(r, "id");
        out_u32(r, id);
        reply_end(r, q);
        return true;
    }
    ack_begin(r, q);
    out_key(r, "id");
    out_u32(r, id);
    out_key(r, "t");
    out_ms(r, t->tl_ms);
    out_str(r, " state=done");
    out_outcome(r, t);
    reply_end(r, q);
    return true;
}

static bool launch_free(robota *r, const request *q)
{
    if (r->has_trial || r->la != LA_IDLE) {
        err_busy(r, q, launch_retry_ms(r));
        return false;
    }
    return true;
}

static void cmd_launch(robota *r, const frame *f, const request *q)
{
    uint32_t id;
    int64_t v;
    uint16_t v_milli;
    if (!session_ok(r, f, q, false))
        return;
    if (number_field(f, "v", &v) != NUM_OK || !launch_id_ok(f, false, &id)) {
        err(r, q, "BAD_ARG");
        return;
    }
    if (answered_as_repeated(r, q, id))
        return;
    if (r->is_estop_latched) {
        err(r, q, "ESTOP");
        return;
    }
    if (v < 0 || v > 1000000) {
        err(r, q, "RANGE");
        return;
    }
    if (!launch_free(r, q))
        return;
    v_milli = (uint16_t)micro_to_milli(v);
    do_launch(r, id, v_milli);
    ack_begin(r, q);
    out_key(r, "id");
    out_u32(r, id);
    out_key(r, "v");
    out_milli(r, v_milli, 3);
    out_key(r, "t");
    out_ms(r, r->now_ms);
    reply_end(r, q);
}

static void cmd_trial(robota *r, const frame *f, const request *q)
{
    uint32_t id;
    int64_t v, dt, a, b;
    int32_t dt_ms;
    /* sid is optional on TRIAL as on LAUNCH (section 4: 1.0 hosts); a wrong one is refused. */
    if (!session_ok(r, f, q, false))
        return;
    if (!launch_id_ok(f, true, &id) || number_field(f, "v", &v) != NUM_OK ||
        number_field(f, "dt", &dt) != NUM_OK || number_field(f, "t1", &a) != NUM_OK ||
        number_field(f, "t2", &b) != NUM_OK) {
        err(r, q, "BAD_ARG");
        return;
    }
    if (answered_as_repeated(r, q, id))
        return;
    if (r->is_estop_latched) {
        err(r, q, "ESTOP");
        return;
    }
    if (v < 0 || v > 1000000 || dt < 0 || dt > (int64_t)ROBOTA_DTMAX_MS * 1000000 ||
        !in_theta(a) || !in_theta(b)) {
        err(r, q, "RANGE");
        return;
    }
    if (!launch_free(r, q))
        return;
    dt_ms = (int32_t)((dt + 500000) / 1000000); /* the robot clock counts whole ms */
    do_launch(r, id, (uint16_t)micro_to_milli(v));
    r->strike_t1_mdeg = micro_to_milli(a);
    r->strike_t2_mdeg = micro_to_milli(b);
    r->strike_at_ms = r->now_ms + (uint32_t)dt_ms;
    r->is_strike_scheduled = true;
    r->trial_owns_arm = true;
    ack_begin(r, q);
    out_key(r, "id");
    out_u32(r, id);
    out_key(r, "t");
    out_ms(r, r->now_ms);
    reply_end(r, q);
}

static void cmd_result(robota *r, const frame *f, const request *q)
{
    uint32_t id;
    const robota_trial *t;
    if (!session_open(r, q))
        return;
    if (integer_field(f, "id", &id) != NUM_OK || id == 0) {
        err(r, q, "BAD_ARG");
        return;
    }
    if (r->has_trial && r->trial.id == id) {
        ack_begin(r, q);
        out_str(r, " state=pending");
        out_key(r, "id");
        out_u32(r, id);
        reply_end(r, q);
        return;
    }
    t = find_result(r, id);
    if (t) {
        ack_begin(r, q);
        out_str(r, " state=done");
        out_record(r, t);
        reply_end(r, q);
        return;
    }
    err_begin(r, q, "UNKNOWN_TRIAL");
    out_key(r, "id");
    out_u32(r, id);
    reply_end(r, q);
}

static void cmd_estop(robota *r, const frame *f, const request *q)
{
    (void)f;
    do_estop(r, "host");
    ack_begin(r, q);
    reply_end(r, q);
}

static void cmd_reset(robota *r, const frame *f, const request *q)
{
    (void)f;
    if (!session_open(r, q))
        return;
    if (r->is_estop_latched) {
        r->is_estop_latched = false;
        evt_begin(r, "ESTOP_RESET");
        out_key(r, "t");
        out_ms(r, r->now_ms);
        send_out(r);
    }
    if (r->sa == SA_STOPPED)
        r->sa = SA_IDLE;
    ack_begin(r, q);
    reply_end(r, q);
}

static void cmd_maint(robota *r, const frame *f, const request *q)
{
    (void)f;
    if (!session_open(r, q))
        return;
    if (r->has_trial) {
        err_busy(r, q, launch_retry_ms(r));
        return;
    }
    board_catapult_maintain();
    ack_begin(r, q);
    reply_end(r, q);
}

typedef struct {
    const char *verb;
    unsigned cap; /* 0: always fitted */
    handler run;
} command;

static const command COMMANDS[] = {
    {"HELLO", 0, cmd_hello},
    {"PING", 0, cmd_ping},
    {"STATE", 0, cmd_state},
    {"TELEM", BOARD_CAP_TELEMETRY, cmd_telem},
    {"HOME", 0, cmd_home},
    {"SET", 0, cmd_set},
    {"STOP", 0, cmd_stop},
    {"LAUNCH", 0, cmd_launch},
    {"STRIKE", 0, cmd_strike},
    {"TRIAL", BOARD_CAP_TRIAL, cmd_trial},
    {"RESULT", 0, cmd_result},
    {"ESTOP", 0, cmd_estop},
    {"RESET", 0, cmd_reset},
    {"MAINT", BOARD_CAP_MAINTENANCE, cmd_maint},
};

static void execute(robota *r, const frame *f)
{
    request q;
    const command *c = NULL;
    const robota_memory_slot *m;
    size_t i;
    q.seq = f->seq;
    q.verb = f->verb;
    q.verb_len = f->verb_len;
    memory_key(f, &q.key);
    /* Section 8: every valid frame re-arms the watchdog. */
    r->last_rx_ms = r->now_ms;
    r->is_watchdog_armed = r->sid != 0;
    r->n_frames++;
    for (i = 0; i < sizeof COMMANDS / sizeof COMMANDS[0]; i++) {
        if (strlen(COMMANDS[i].verb) == f->verb_len &&
            memcmp(COMMANDS[i].verb, f->verb, f->verb_len) == 0)
            c = &COMMANDS[i];
    }
    if (c && c->run == cmd_hello) {
        /* Section 4: a retry of the opening HELLO is answered from memory; any other HELLO
         * first forgets every remembered reply. */
        if (r->has_hello && memory_match(&r->hello, &q.key)) {
            tx_put(r, r->hello_reply, r->hello.reply_len);
            return;
        }
        memory_clear(r);
        cmd_hello(r, f, &q);
        return;
    }
    m = memory_find(r, &q.key);
    if (m) {
        tx_put(r, r->pool + m->reply_off, m->reply_len);
        return;
    }
    if (!c)
        err(r, &q, "UNKNOWN_CMD");
    else if (c->cap && !(board_caps() & c->cap))
        err(r, &q, "UNSUPPORTED");
    else if (c->run == cmd_estop || c->run == cmd_ping || c->run == cmd_state || r->sid)
        c->run(r, f, &q);
    else
        err(r, &q, "NO_SESSION");
}

/* ---- Parser (section 2) ---------------------------------------------------------------------- */

static void frame_complete(robota *r)
{
    frame f;
    size_t len = r->rx_len;
    if (len && r->rx[len - 1] == '\r')
        len--;
    if (parse_frame(r->rx, len, &f))
        execute(r, &f);
    else
        r->n_bad_frames++;
}

void robota_feed(robota *r, const uint8_t *data, size_t n)
{
    size_t i;
    r->now_ms = board_clock_ms();
    for (i = 0; i < n; i++) {
        char c = (char)data[i];
        if (c == '$') {
            if (r->rx_state == 1)
                r->n_bad_frames++; /* a partial frame cut by a new `$` */
            r->rx_state = 1;
            r->rx_len = 0;
            r->rx[r->rx_len++] = c;
        } else if (r->rx_state == 0) {
            continue;
        } else if (c == '\n') {
            frame_complete(r);
            r->rx_state = 0;
        } else if (r->rx_len >= ROBOTA_FRAME_MAX - 1) {
            r->n_bad_frames++; /* 512 bytes and no `\n`: drop, hunt for the next `$` */
            r->rx_state = 0;
        } else {
            r->rx[r->rx_len++] = c;
        }
    }
}

/* ---- Timers ------------------------------------------------------------------------------------ */

/* Section 6: a sample every 1000/hz ms of robot time. A tick that came late sends the samples
 * it owes one after another (at most 20 periods' worth); further behind than that, the link
 * stalled and the backlog is skipped rather than sent as a burst. */
static uint32_t tel_due_ms(const robota *r)
{
    return r->tel_start_ms + (uint32_t)(((uint64_t)r->tel_k * 1000u) / r->tel_hz);
}

static void tick_telemetry(robota *r)
{
    uint32_t period_ms;
    if (!r->tel_hz || (int32_t)(r->now_ms - tel_due_ms(r)) < 0)
        return;
    period_ms = 1000u / r->tel_hz;
    if (r->now_ms - tel_due_ms(r) > 20u * (period_ms ? period_ms : 1u))
        r->tel_k = (uint32_t)(((uint64_t)(r->now_ms - r->tel_start_ms) * r->tel_hz) / 1000u);
    while ((int32_t)(r->now_ms - tel_due_ms(r)) >= 0) {
        send_tel(r);
        r->tel_k++;
    }
}

void robota_tick(robota *r)
{
    uint32_t hit_ms;
    r->now_ms = board_clock_ms();

    if (board_estop_pressed())
        do_estop(r, "button");

    if (r->la == LA_LAUNCHING && (int32_t)(r->now_ms - r->la_until_ms) >= 0) {
        r->la = LA_RETURNING;
        r->la_until_ms += ROBOTA_LAUNCH_RETURN_MS;
    }
    if (r->la == LA_RETURNING && (int32_t)(r->now_ms - r->la_until_ms) >= 0)
        r->la = LA_IDLE;

    if (r->is_strike_scheduled && (int32_t)(r->now_ms - r->strike_at_ms) >= 0) {
        r->is_strike_scheduled = false;
        do_strike(r, r->strike_t1_mdeg, r->strike_t2_mdeg, r->strike_at_ms);
    }
    if (r->sa == SA_STRIKING && !board_arm_is_moving()) {
        r->sa = SA_IDLE;
        r->trial_owns_arm = r->is_strike_scheduled;
    }
    if (r->sa == SA_TRACKING && !board_arm_is_moving())
        r->sa = SA_IDLE;

    if (r->has_trial) {
        bool has_sensor = (board_caps() & BOARD_CAP_HIT_SENSOR) != 0;
        if (has_sensor && board_hit_sensor(&hit_ms)) {
            decide(r, OUT_HIT, hit_ms);
        } else if (board_ball_is_gone() && r->sa != SA_STRIKING && !r->is_strike_scheduled) {
            /* Section 6: MISS once the ball's window passed or the swing ended, the later. */
            decide(r, has_sensor ? OUT_MISS : OUT_UNKNOWN, r->now_ms);
        }
    }

#ifndef FAULT_NO_WATCHDOG
    if (r->is_watchdog_armed && r->now_ms - r->last_rx_ms > r->wdog_ms) {
        /* Section 8: once per silence (disarmed until the next valid frame). */
        uint32_t silent_ms = r->now_ms - r->last_rx_ms;
        r->is_watchdog_armed = false;
        board_arm_hold();
        r->sa = SA_STOPPED;
        r->is_strike_scheduled = false;
        r->trial_owns_arm = false;
        evt_begin(r, "WATCHDOG");
        out_key(r, "silent");
        out_u32(r, silent_ms);
        out_key(r, "t");
        out_ms(r, r->now_ms);
        send_out(r);
        abort_trial(r, WHY_WATCHDOG);
    }
#endif
    tick_telemetry(r);
}

void robota_init(robota *r)
{
    memset(r, 0, sizeof *r);
    r->now_ms = board_clock_ms();
    r->next_sid = board_entropy();
    if (r->next_sid == 0)
        r->next_sid = 1; /* 0 means "no session" */
    r->wdog_ms = ROBOTA_WDOG_MS;
    evt_begin(r, "BOOT");
    out_str(r, " fw=" ROBOTA_FW_VERSION);
    out_key(r, "t");
    out_ms(r, r->now_ms);
    send_out(r);
}
