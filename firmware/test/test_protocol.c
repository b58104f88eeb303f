/* test_protocol.c - the C codec against firmware/vectors.json, corruption and random input. */
#include <string.h>

#include "protocol.h"
#include "test.h"
#include "vectors.h" /* generated from vectors.json */

static uint32_t rng_state = 0x12345678u;

static uint32_t rng(void)
{
    rng_state ^= rng_state << 13; /* xorshift32: deterministic, so failures reproduce */
    rng_state ^= rng_state >> 17;
    rng_state ^= rng_state << 5;
    return rng_state;
}

/* Independent CRC (bitwise over a different loop shape) to check accepted frames against. */
static uint16_t crc_ref(const uint8_t *d, int n)
{
    uint16_t crc = 0xFFFF;
    int i, b;
    for (i = 0; i < n; i++)
        for (b = 7; b >= 0; b--) {
            int top = ((crc >> 15) ^ (d[i] >> b)) & 1;
            crc = (uint16_t)(crc << 1);
            if (top)
                crc ^= 0x1021;
        }
    return crc;
}

typedef struct {
    int ok;
    uint16_t rejected[PROTO_RESULT_COUNT];
    proto_frame_t frames[8];
    uint8_t results[8];
    int n; /* results recorded (accepted or rejected), up to 8 */
    int max_len;
} feed_result_t;

static void feed(const uint8_t *data, int n, uint8_t dir, feed_result_t *r)
{
    proto_rx_t rx;
    proto_frame_t f;
    int i;
    memset(r, 0, sizeof *r);
    proto_rx_init(&rx);
    for (i = 0; i < n; i++) {
        uint8_t res;
        memset(&f, 0, sizeof f);
        res = proto_rx_byte(&rx, data[i], dir, &f);
        if (rx.len > r->max_len)
            r->max_len = rx.len;
        if (res == PROTO_RX_NONE)
            continue;
        if (res == PROTO_OK)
            r->ok++;
        else
            r->rejected[res]++;
        if (r->n < 8) {
            r->frames[r->n] = f;
            r->results[r->n] = res;
            r->n++;
        }
    }
}

static int total_rejected(const feed_result_t *r)
{
    int i, t = 0;
    for (i = 0; i < PROTO_RESULT_COUNT; i++)
        t += r->rejected[i];
    return t;
}

/* Same frame: the decoded one re-encodes to the vector's wire bytes. */
static int same_frame(const proto_frame_t *got, const vec_frame_t *v)
{
    uint8_t wire[PROTO_MAX_WIRE];
    uint8_t n = proto_encode(got, wire);
    return got->type == v->frame.type && got->seq == v->frame.seq && n == v->wire_len &&
           memcmp(wire, v->wire, n) == 0;
}

static void test_crc_and_cobs(void)
{
    static const struct {
        uint8_t raw_len;
        uint8_t raw[6];
        uint8_t enc_len;
        uint8_t enc[7];
    } cobs[] = {
        {1, {0x00}, 2, {0x01, 0x01}},
        {2, {0x00, 0x00}, 3, {0x01, 0x01, 0x01}},
        {4, {0x11, 0x22, 0x00, 0x33}, 5, {0x03, 0x11, 0x22, 0x02, 0x33}},
        {4, {0x11, 0x22, 0x33, 0x44}, 5, {0x05, 0x11, 0x22, 0x33, 0x44}},
        {4, {0x11, 0x00, 0x00, 0x00}, 5, {0x02, 0x11, 0x01, 0x01, 0x01}},
    };
    uint8_t out[80], back[80], n, i, len;
    int k;
    CHECK_EQ(proto_crc16((const uint8_t *)"123456789", 9), VEC_CRC_CHECK);
    CHECK_EQ(crc_ref((const uint8_t *)"123456789", 9), 0x29B1);
    for (i = 0; i < sizeof cobs / sizeof cobs[0]; i++) {
        n = proto_cobs_encode(cobs[i].raw, cobs[i].raw_len, out);
        CHECK_EQ(n, cobs[i].enc_len);
        CHECK(memcmp(out, cobs[i].enc, n) == 0);
        CHECK_EQ(proto_cobs_decode(out, n, back, &len), PROTO_OK);
        CHECK_EQ(len, cobs[i].raw_len);
        CHECK(memcmp(back, cobs[i].raw, len) == 0);
    }
    for (k = 0; k < 2000; k++) { /* random round trips: no zero inside, exact inverse */
        uint8_t raw[63], m = (uint8_t)(rng() % 64);
        for (i = 0; i < m; i++)
            raw[i] = (uint8_t)(rng() % 4 == 0 ? 0 : rng());
        n = proto_cobs_encode(raw, m, out);
        CHECK_EQ(n, m + 1);
        CHECK(memchr(out, 0, n) == NULL);
        CHECK_EQ(proto_cobs_decode(out, n, back, &len), PROTO_OK);
        CHECK_EQ(len, m);
        CHECK(m == 0 || memcmp(raw, back, m) == 0);
    }
    out[0] = 0x05; /* code overruns the chunk */
    CHECK_EQ(proto_cobs_decode(out, 3, back, &len), PROTO_BAD_COBS);
    out[0] = 0x00;
    CHECK_EQ(proto_cobs_decode(out, 1, back, &len), PROTO_BAD_COBS);
}

static void test_vector_frames(void)
{
    int i;
    for (i = 0; i < VEC_FRAME_COUNT; i++) {
        const vec_frame_t *v = &vec_frames[i];
        uint8_t body[PROTO_MAX_BODY], wire[PROTO_MAX_WIRE];
        feed_result_t r;
        uint8_t dir_ok;
        CHECK_EQ(proto_encode_body(&v->frame, body), v->body_len);
        CHECK(memcmp(body, v->body, v->body_len) == 0);
        CHECK_EQ(proto_encode(&v->frame, wire), v->wire_len);
        CHECK(memcmp(wire, v->wire, v->wire_len) == 0);
        CHECK_EQ(crc_ref(v->body, v->body_len - 2),
                 v->body[v->body_len - 2] | v->body[v->body_len - 1] << 8);
        feed(v->wire, v->wire_len, PROTO_DIR_ANY, &r);
        CHECK_EQ(r.ok, 1);
        CHECK(r.n == 1 && same_frame(&r.frames[0], v));
        /* the follower knows only host -> follower types */
        feed(v->wire, v->wire_len, PROTO_DIR_TO_FOLLOWER, &r);
        dir_ok = v->frame.type == PROTO_TYPE_MOTION || v->frame.type == PROTO_TYPE_STOP;
        CHECK_EQ(r.ok, dir_ok);
        CHECK_EQ(r.rejected[PROTO_UNKNOWN_TYPE], !dir_ok);
        if (r.ok != dir_ok)
            fprintf(stderr, "  frame vector %s\n", v->name);
    }
}

static void test_vector_rejects(void)
{
    int i, d;
    for (i = 0; i < VEC_REJECT_COUNT; i++) {
        const vec_reject_t *v = &vec_rejects[i];
        for (d = 0; d < 2; d++) {
            uint8_t want = d ? v->follower_reason : v->host_reason;
            feed_result_t r;
            feed(v->wire, v->wire_len, d ? PROTO_DIR_TO_FOLLOWER : PROTO_DIR_ANY, &r);
            CHECK_EQ(r.n, 1);
            CHECK_EQ(r.results[0], want);
            if (r.n != 1 || r.results[0] != want)
                fprintf(stderr, "  reject vector %s dir %d: got %d\n", v->name, d, r.results[0]);
        }
    }
}

static void check_stream(const vec_stream_t *s, int follower, const uint8_t *data, int n)
{
    feed_result_t r;
    const vec_expect_t *want = follower ? s->fol : s->host;
    const uint16_t *rej = follower ? s->fol_rej : s->host_rej;
    int want_n = follower ? s->fol_n : s->host_n;
    int i, got = 0;
    feed(data, n, follower ? PROTO_DIR_TO_FOLLOWER : PROTO_DIR_ANY, &r);
    for (i = 0; i < r.n; i++) {
        const proto_frame_t *f = &r.frames[i];
        /* what the follower obeys: accepted frames, and a STOP with an unknown reason */
        int taken = r.results[i] == PROTO_OK ||
                    (follower && r.results[i] == PROTO_BAD_VALUE && f->type == PROTO_TYPE_STOP);
        if (!taken)
            continue;
        if (got < want_n) {
            const vec_expect_t *e = &want[got];
            if (e->index >= 0)
                CHECK(same_frame(f, &vec_frames[e->index]));
            else
                CHECK(f->type == e->type && f->seq == e->seq);
        }
        got++;
    }
    CHECK_EQ(got, want_n);
    for (i = 1; i < PROTO_RESULT_COUNT; i++)
        CHECK_EQ(r.rejected[i], rej[i]);
    CHECK(r.max_len <= PROTO_MAX_ENCODED);
}

static void test_vector_streams(void)
{
    int i;
    for (i = 0; i < VEC_STREAM_COUNT; i++) {
        check_stream(&vec_streams[i], 0, vec_streams[i].wire, vec_streams[i].wire_len);
        check_stream(&vec_streams[i], 1, vec_streams[i].wire, vec_streams[i].wire_len);
    }
}

/* Every single-byte change and every bit flip of every vector frame is rejected. */
static void test_exhaustive_corruption(void)
{
    int i, pos, val, accepted = 0, tried = 0;
    for (i = 0; i < VEC_FRAME_COUNT; i++) {
        const vec_frame_t *v = &vec_frames[i];
        uint8_t buf[80];
        feed_result_t r;
        for (pos = 0; pos < v->wire_len - 1; pos++)
            for (val = 0; val < 256; val++) {
                if (val == v->wire[pos])
                    continue;
                memcpy(buf, v->wire, v->wire_len);
                buf[pos] = (uint8_t)val;
                buf[v->wire_len] = 0x00; /* close any split-off remainder */
                feed(buf, v->wire_len + 1, PROTO_DIR_ANY, &r);
                tried++;
                accepted += r.ok;
            }
    }
    CHECK(tried > 50000);
    CHECK_EQ(accepted, 0);
}

/* Random streams: the buffer stays bounded, and whatever is accepted has a valid CRC. */
static void test_random_bytes(void)
{
    static uint8_t data[20000];
    uint8_t body[PROTO_MAX_ENCODED];
    proto_rx_t rx;
    proto_frame_t f;
    int i, accepted = 0, bad = 0, chunks = 0;
    uint8_t chunk[PROTO_MAX_ENCODED], clen = 0, len;
    for (i = 0; i < (int)sizeof data; i++)
        data[i] = (uint8_t)(rng() % 16 == 0 ? 0 : rng());
    proto_rx_init(&rx);
    for (i = 0; i < (int)sizeof data; i++) {
        uint8_t res = proto_rx_byte(&rx, data[i], PROTO_DIR_ANY, &f);
        CHECK(rx.len <= PROTO_MAX_ENCODED);
        if (data[i] != 0 && clen < PROTO_MAX_ENCODED)
            chunk[clen++] = data[i];
        if (res == PROTO_OK) { /* re-check independently: COBS, then the CRC over the body */
            accepted++;
            if (proto_cobs_decode(chunk, clen, body, &len) != PROTO_OK ||
                crc_ref(body, len - 2) != (body[len - 2] | body[len - 1] << 8))
                bad++;
        }
        if (res != PROTO_RX_NONE)
            chunks++;
        if (data[i] == 0)
            clen = 0;
    }
    CHECK(chunks > 500);
    CHECK_EQ(bad, 0);
    CHECK(accepted <= 1); /* 2^-16 per chunk by chance */
}

/* Resynchronisation: after garbage, the frame after the next delimiter is received. */
static void test_resync(void)
{
    const vec_frame_t *v = &vec_frames[0];
    uint8_t buf[400];
    int k, n, i, lost = 0;
    for (k = 0; k < 500; k++) {
        feed_result_t r;
        int glen = (int)(rng() % 200);
        for (n = 0; n < glen; n++)
            buf[n] = (uint8_t)(rng() | 1); /* no delimiter in the garbage */
        memcpy(buf + n, v->wire, v->wire_len); /* merges with the garbage: may be lost */
        n += v->wire_len;
        memcpy(buf + n, v->wire, v->wire_len); /* must be received */
        n += v->wire_len;
        feed(buf, n, PROTO_DIR_ANY, &r);
        CHECK(r.ok >= 1);
        for (i = 0; i < r.n; i++)
            if (r.results[i] == PROTO_OK)
                CHECK(same_frame(&r.frames[i], v));
        lost += r.ok == 1;
        CHECK(r.max_len <= PROTO_MAX_ENCODED);
    }
    CHECK(lost > 0); /* the hit frame is indeed lost sometimes: the test does test it */
}

static void test_overflow_boundaries(void)
{
    uint8_t buf[1200];
    feed_result_t r;
    memset(buf, 0x41, sizeof buf);
    buf[64] = 0x00; /* exactly 64 bytes: a (bad) frame, not an overflow */
    feed(buf, 65, PROTO_DIR_ANY, &r);
    CHECK_EQ(r.rejected[PROTO_OVERFLOW], 0);
    CHECK_EQ(total_rejected(&r), 1);
    buf[64] = 0x41;
    buf[65] = 0x00; /* 65 bytes: overflow, once */
    feed(buf, 66, PROTO_DIR_ANY, &r);
    CHECK_EQ(r.rejected[PROTO_OVERFLOW], 1);
    CHECK_EQ(total_rejected(&r), 1);
    memset(buf, 0x41, sizeof buf); /* a 1100-byte run, then a good frame */
    memcpy(buf + 1100, vec_frames[0].wire, vec_frames[0].wire_len);
    buf[1099] = 0x00;
    feed(buf, 1100 + vec_frames[0].wire_len, PROTO_DIR_ANY, &r);
    CHECK_EQ(r.rejected[PROTO_OVERFLOW], 1);
    CHECK_EQ(total_rejected(&r), 1);
    CHECK_EQ(r.ok, 1);
}

static void test_encode_rejects_bad_fields(void)
{
    proto_frame_t f;
    uint8_t wire[PROTO_MAX_WIRE];
    float zero = 0.0f;
    memset(&f, 0, sizeof f);
    f.type = PROTO_TYPE_MOTION;
    f.u.motion.lift_mm_s = 10000.5f;
    CHECK_EQ(proto_encode(&f, wire), 0);
    f.u.motion.lift_mm_s = zero / zero; /* NaN */
    CHECK_EQ(proto_encode(&f, wire), 0);
    f.u.motion.lift_mm_s = 0.0f;
    f.u.motion.flags = 0x04;
    CHECK_EQ(proto_encode(&f, wire), 0);
    memset(&f, 0, sizeof f);
    f.type = PROTO_TYPE_TELEMETRY;
    f.u.telemetry.faults = 0x1000;
    CHECK_EQ(proto_encode(&f, wire), 0);
    f.u.telemetry.faults = 0x0FFF;
    CHECK_EQ(proto_encode(&f, wire), 44);
    f.type = 0x03;
    CHECK_EQ(proto_encode(&f, wire), 0);
    CHECK_EQ(proto_seq_delta(0, 65535), 1);
    CHECK_EQ(proto_seq_delta(65535, 0), -1);
    CHECK_EQ(proto_seq_delta(32768, 0), -32768);
}

void test_protocol(void)
{
    test_crc_and_cobs();
    test_vector_frames();
    test_vector_rejects();
    test_vector_streams();
    test_exhaustive_corruption();
    test_random_bytes();
    test_resync();
    test_overflow_boundaries();
    test_encode_rejects_bad_fields();
}
