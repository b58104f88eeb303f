/* protocol.c - codec of docs/protocol.md; plain C99, no AVR includes. */
#include "protocol.h"

#include <string.h>

uint16_t proto_crc16(const uint8_t *data, uint8_t n)
{
    uint16_t crc = 0xFFFF; /* CRC-16/CCITT-FALSE: poly 0x1021, MSB first, no final xor */
    uint8_t i, b;
    for (i = 0; i < n; i++) {
        crc ^= (uint16_t)data[i] << 8;
        for (b = 0; b < 8; b++)
            crc = (crc & 0x8000) ? (uint16_t)((crc << 1) ^ 0x1021) : (uint16_t)(crc << 1);
    }
    return crc;
}

uint8_t proto_cobs_encode(const uint8_t *in, uint8_t n, uint8_t *out)
{
    uint8_t code_at = 0, o = 1, i;
    for (i = 0; i < n; i++) {
        if (in[i] == 0) {
            out[code_at] = (uint8_t)(o - code_at);
            code_at = o++;
        } else {
            out[o++] = in[i];
        }
    }
    out[code_at] = (uint8_t)(o - code_at);
    return o;
}

uint8_t proto_cobs_decode(const uint8_t *in, uint8_t n, uint8_t *out, uint8_t *out_n)
{
    uint8_t i = 0, o = 0, code, k;
    while (i < n) {
        code = in[i];
        if (code == 0 || (uint16_t)i + code > n)
            return PROTO_BAD_COBS;
        for (k = 1; k < code; k++) {
            if (in[i + k] == 0)
                return PROTO_BAD_COBS;
            out[o++] = in[i + k];
        }
        i = (uint8_t)(i + code);
        if (code != 0xFF && i < n)
            out[o++] = 0;
    }
    *out_n = o;
    return PROTO_OK;
}

/* --- little-endian field access (byte by byte: no alignment or aliasing assumptions) ------ */

static void put_u16(uint8_t *p, uint16_t v)
{
    p[0] = (uint8_t)v;
    p[1] = (uint8_t)(v >> 8);
}

static void put_u32(uint8_t *p, uint32_t v)
{
    put_u16(p, (uint16_t)v);
    put_u16(p + 2, (uint16_t)(v >> 16));
}

static void put_f32(uint8_t *p, float f)
{
    uint32_t v;
    memcpy(&v, &f, 4); /* binary32 on avr-gcc and on the host */
    put_u32(p, v);
}

static uint16_t get_u16(const uint8_t *p)
{
    return (uint16_t)(p[0] | (uint16_t)p[1] << 8);
}

static uint32_t get_u32(const uint8_t *p)
{
    return get_u16(p) | (uint32_t)get_u16(p + 2) << 16;
}

static float get_f32(const uint8_t *p)
{
    uint32_t v = get_u32(p);
    float f;
    memcpy(&f, &v, 4);
    return f;
}

/* Finite and |f| <= bound (NaN fails every comparison). */
static uint8_t in_bound(float f, float bound)
{
    return f >= -bound && f <= bound;
}

/* --- encoding ------------------------------------------------------------------------------ */

static uint8_t encode_payload(const proto_frame_t *f, uint8_t *p)
{
    uint8_t i;
    switch (f->type) {
    case PROTO_TYPE_MOTION: {
        const proto_motion_t *m = &f->u.motion;
        if (!in_bound(m->left_wheel_mm_s, PROTO_MAX_SPEED_MM_S) ||
            !in_bound(m->right_wheel_mm_s, PROTO_MAX_SPEED_MM_S) ||
            !in_bound(m->lift_mm_s, PROTO_MAX_SPEED_MM_S) ||
            !in_bound(m->arm_mm_s, PROTO_MAX_SPEED_MM_S) ||
            m->outrigger > PROTO_OUTRIGGER_DEPLOY || (m->flags & ~PROTO_FLAGS_VALID))
            return 0;
        put_f32(p, m->left_wheel_mm_s);
        put_f32(p + 4, m->right_wheel_mm_s);
        put_f32(p + 8, m->lift_mm_s);
        put_f32(p + 12, m->arm_mm_s);
        p[16] = m->outrigger;
        p[17] = m->flags;
        return PROTO_MOTION_LEN;
    }
    case PROTO_TYPE_STOP:
        if (f->u.stop_reason > PROTO_STOP_SHUTDOWN)
            return 0;
        p[0] = f->u.stop_reason;
        return PROTO_STOP_LEN;
    case PROTO_TYPE_READY:
        p[0] = f->u.ready_version;
        return PROTO_READY_LEN;
    case PROTO_TYPE_TELEMETRY: {
        const proto_telemetry_t *t = &f->u.telemetry;
        if (!in_bound(t->left_wheel_mm_s, PROTO_MAX_SPEED_MM_S) ||
            !in_bound(t->right_wheel_mm_s, PROTO_MAX_SPEED_MM_S) ||
            !in_bound(t->lift_position_mm, PROTO_MAX_POSITION_MM) ||
            !in_bound(t->arm_position_mm, PROTO_MAX_POSITION_MM) ||
            t->outrigger > PROTO_OUTRIGGER_STATE_MOVING || (t->faults & ~PROTO_FAULTS_VALID))
            return 0;
        for (i = 0; i < 4; i++) {
            put_u16(p + 2 * i, t->ranges_mm[i]);
            p[8 + i] = t->range_status[i];
        }
        put_f32(p + 12, t->left_wheel_mm_s);
        put_f32(p + 16, t->right_wheel_mm_s);
        put_f32(p + 20, t->lift_position_mm);
        put_f32(p + 24, t->arm_position_mm);
        p[28] = t->outrigger;
        put_u16(p + 29, t->faults);
        put_u32(p + 31, t->uptime_ms);
        put_u16(p + 35, t->last_command_seq);
        return PROTO_TELEMETRY_LEN;
    }
    default:
        return 0;
    }
}

uint8_t proto_encode_body(const proto_frame_t *f, uint8_t *body)
{
    uint8_t n = encode_payload(f, body + 3);
    if (n == 0)
        return 0;
    body[0] = f->type;
    put_u16(body + 1, f->seq);
    n = (uint8_t)(n + 3);
    put_u16(body + n, proto_crc16(body, n));
    return (uint8_t)(n + 2);
}

uint8_t proto_encode(const proto_frame_t *f, uint8_t *wire)
{
    uint8_t body[PROTO_MAX_BODY];
    uint8_t n = proto_encode_body(f, body);
    if (n == 0)
        return 0;
    n = proto_cobs_encode(body, n, wire);
    wire[n] = 0x00;
    return (uint8_t)(n + 1);
}

/* --- decoding ------------------------------------------------------------------------------ */

static uint8_t payload_len(uint8_t type, uint8_t dir)
{
    switch (type) {
    case PROTO_TYPE_MOTION:
        return PROTO_MOTION_LEN;
    case PROTO_TYPE_STOP:
        return PROTO_STOP_LEN;
    case PROTO_TYPE_TELEMETRY:
        return dir == PROTO_DIR_ANY ? PROTO_TELEMETRY_LEN : 0;
    case PROTO_TYPE_READY:
        return dir == PROTO_DIR_ANY ? PROTO_READY_LEN : 0;
    default:
        return 0;
    }
}

static uint8_t parse_payload(const uint8_t *p, proto_frame_t *f)
{
    uint8_t i;
    switch (f->type) {
    case PROTO_TYPE_MOTION: {
        proto_motion_t *m = &f->u.motion;
        m->left_wheel_mm_s = get_f32(p);
        m->right_wheel_mm_s = get_f32(p + 4);
        m->lift_mm_s = get_f32(p + 8);
        m->arm_mm_s = get_f32(p + 12);
        m->outrigger = p[16];
        m->flags = p[17];
        if (!in_bound(m->left_wheel_mm_s, PROTO_MAX_SPEED_MM_S) ||
            !in_bound(m->right_wheel_mm_s, PROTO_MAX_SPEED_MM_S) ||
            !in_bound(m->lift_mm_s, PROTO_MAX_SPEED_MM_S) ||
            !in_bound(m->arm_mm_s, PROTO_MAX_SPEED_MM_S) ||
            m->outrigger > PROTO_OUTRIGGER_DEPLOY || (m->flags & ~PROTO_FLAGS_VALID))
            return PROTO_BAD_VALUE;
        return PROTO_OK;
    }
    case PROTO_TYPE_STOP:
        f->u.stop_reason = p[0];
        return p[0] > PROTO_STOP_SHUTDOWN ? PROTO_BAD_VALUE : PROTO_OK;
    case PROTO_TYPE_READY:
        f->u.ready_version = p[0];
        return PROTO_OK;
    default: { /* PROTO_TYPE_TELEMETRY: payload_len admits nothing else */
        proto_telemetry_t *t = &f->u.telemetry;
        for (i = 0; i < 4; i++) {
            t->ranges_mm[i] = get_u16(p + 2 * i);
            t->range_status[i] = p[8 + i];
        }
        t->left_wheel_mm_s = get_f32(p + 12);
        t->right_wheel_mm_s = get_f32(p + 16);
        t->lift_position_mm = get_f32(p + 20);
        t->arm_position_mm = get_f32(p + 24);
        t->outrigger = p[28];
        t->faults = get_u16(p + 29);
        t->uptime_ms = get_u32(p + 31);
        t->last_command_seq = get_u16(p + 35);
        if (!in_bound(t->left_wheel_mm_s, PROTO_MAX_SPEED_MM_S) ||
            !in_bound(t->right_wheel_mm_s, PROTO_MAX_SPEED_MM_S) ||
            !in_bound(t->lift_position_mm, PROTO_MAX_POSITION_MM) ||
            !in_bound(t->arm_position_mm, PROTO_MAX_POSITION_MM) ||
            t->outrigger > PROTO_OUTRIGGER_STATE_MOVING || (t->faults & ~PROTO_FAULTS_VALID))
            return PROTO_BAD_VALUE;
        return PROTO_OK;
    }
    }
}

uint8_t proto_decode_body(const uint8_t *body, uint8_t n, uint8_t dir, proto_frame_t *f)
{
    uint8_t want;
    if (n < 5)
        return PROTO_BAD_LENGTH;
    if (proto_crc16(body, (uint8_t)(n - 2)) != get_u16(body + n - 2))
        return PROTO_BAD_CRC;
    want = payload_len(body[0], dir);
    if (want == 0)
        return PROTO_UNKNOWN_TYPE;
    if ((uint8_t)(n - 5) != want)
        return PROTO_BAD_LENGTH;
    f->type = body[0];
    f->seq = get_u16(body + 1);
    return parse_payload(body + 3, f);
}

uint8_t proto_decode_chunk(const uint8_t *chunk, uint8_t n, uint8_t dir, proto_frame_t *f)
{
    uint8_t body[PROTO_MAX_ENCODED];
    uint8_t len;
    if (n > PROTO_MAX_ENCODED)
        return PROTO_BAD_LENGTH;
    if (proto_cobs_decode(chunk, n, body, &len) != PROTO_OK)
        return PROTO_BAD_COBS;
    return proto_decode_body(body, len, dir, f);
}

void proto_rx_init(proto_rx_t *rx)
{
    rx->len = 0;
    rx->discarding = 0;
}

uint8_t proto_rx_byte(proto_rx_t *rx, uint8_t byte, uint8_t dir, proto_frame_t *f)
{
    uint8_t n;
    if (byte != 0x00) {
        if (rx->discarding)
            return PROTO_RX_NONE;
        if (rx->len >= PROTO_MAX_ENCODED) { /* the 65th byte of a run: count once, drop the run */
            rx->discarding = 1;
            rx->len = 0;
            return PROTO_OVERFLOW;
        }
        rx->buf[rx->len++] = byte;
        return PROTO_RX_NONE;
    }
    if (rx->discarding) { /* this delimiter ends the overflowed run */
        rx->discarding = 0;
        return PROTO_RX_NONE;
    }
    n = rx->len;
    rx->len = 0;
    if (n == 0)
        return PROTO_RX_NONE; /* empty frame (00 00): ignored, not counted */
    return proto_decode_chunk(rx->buf, n, dir, f);
}
