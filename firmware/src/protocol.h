/* protocol.h - host <-> follower serial protocol version 1 (docs/protocol.md), plain C.
 *
 * Sans-IO: bytes in, frames out; no registers, no clock. Compiled into the firmware and into
 * the host-native tests. Wire: COBS(body) 0x00; body: type:u8 seq:u16 payload crc:u16, every
 * multi-byte field little-endian, CRC-16/CCITT-FALSE over type|seq|payload.
 */
#ifndef LFR_PROTOCOL_H
#define LFR_PROTOCOL_H

#include <stdint.h>

#define PROTO_VERSION 1
#define PROTO_MAX_ENCODED 64 /* bytes between delimiters a receiver keeps */
#define PROTO_MAX_BODY 42    /* TELEMETRY: 3 + 37 + 2 */
#define PROTO_MAX_WIRE 44    /* TELEMETRY on the wire, delimiter included */
#define PROTO_MAX_SPEED_MM_S 10000.0f
#define PROTO_MAX_POSITION_MM 100000.0f

#define PROTO_TYPE_MOTION 0x01
#define PROTO_TYPE_STOP 0x02
#define PROTO_TYPE_TELEMETRY 0x81
#define PROTO_TYPE_READY 0x82

#define PROTO_MOTION_LEN 18
#define PROTO_STOP_LEN 1
#define PROTO_TELEMETRY_LEN 37
#define PROTO_READY_LEN 1

#define PROTO_OUTRIGGER_HOLD 0
#define PROTO_OUTRIGGER_RETRACT 1
#define PROTO_OUTRIGGER_DEPLOY 2

#define PROTO_OUTRIGGER_STATE_UNKNOWN 0
#define PROTO_OUTRIGGER_STATE_RETRACTED 1
#define PROTO_OUTRIGGER_STATE_DEPLOYED 2
#define PROTO_OUTRIGGER_STATE_MOVING 3

#define PROTO_FLAG_EMERGENCY_STOP 0x01
#define PROTO_FLAG_CLEAR_FAULTS 0x02
#define PROTO_FLAGS_VALID 0x03

#define PROTO_STOP_REQUESTED 0
#define PROTO_STOP_STREAM_STALE 1
#define PROTO_STOP_EMERGENCY 2
#define PROTO_STOP_SHUTDOWN 3

/* TELEMETRY fault bits */
#define PROTO_FAULT_WATCHDOG_TRIPPED 0x0001
#define PROTO_FAULT_EMERGENCY_STOP 0x0002
#define PROTO_FAULT_WHEEL_DRIVER 0x0004
#define PROTO_FAULT_LIFT_DRIVER 0x0008
#define PROTO_FAULT_ARM_DRIVER 0x0010
#define PROTO_FAULT_OUTRIGGER_DRIVER 0x0020
#define PROTO_FAULT_TOF_FAILED 0x0040
#define PROTO_FAULT_RX_REJECTED 0x0080
#define PROTO_FAULT_LIMIT_REACHED 0x0100
#define PROTO_FAULT_WATCHDOG_RESET 0x0200
#define PROTO_FAULT_BROWN_OUT_RESET 0x0400
#define PROTO_FAULT_POWER_ON_RESET 0x0800
#define PROTO_FAULTS_VALID 0x0FFF
#define PROTO_FAULTS_RESET_CAUSE 0x0E00
#define PROTO_FAULTS_DRIVERS 0x003C

/* Decode results: 0 accepted, else the reject reason (docs/protocol.md receiver rules). */
enum proto_result {
    PROTO_OK = 0,
    PROTO_BAD_COBS,
    PROTO_BAD_CRC,
    PROTO_BAD_LENGTH,
    PROTO_UNKNOWN_TYPE,
    PROTO_BAD_VALUE,
    PROTO_OVERFLOW,
    PROTO_RESULT_COUNT
};
#define PROTO_RX_NONE 0xFF /* proto_rx_byte: no chunk ended with this byte */

/* Which types a decoder knows: the host decodes all four; the follower only host -> follower. */
#define PROTO_DIR_ANY 0
#define PROTO_DIR_TO_FOLLOWER 1

typedef struct {
    float left_wheel_mm_s, right_wheel_mm_s, lift_mm_s, arm_mm_s;
    uint8_t outrigger, flags;
} proto_motion_t;

typedef struct {
    uint16_t ranges_mm[4];
    uint8_t range_status[4];
    float left_wheel_mm_s, right_wheel_mm_s, lift_position_mm, arm_position_mm;
    uint8_t outrigger;
    uint16_t faults;
    uint32_t uptime_ms;
    uint16_t last_command_seq;
} proto_telemetry_t;

typedef struct {
    uint8_t type;
    uint16_t seq;
    union {
        proto_motion_t motion;
        uint8_t stop_reason;
        proto_telemetry_t telemetry;
        uint8_t ready_version;
    } u;
} proto_frame_t;

/* Incremental receiver: one byte at a time (the UART ring buffer drains into it). */
typedef struct {
    uint8_t buf[PROTO_MAX_ENCODED];
    uint8_t len;
    uint8_t discarding; /* an overflowed run: drop everything up to the next delimiter */
} proto_rx_t;

uint16_t proto_crc16(const uint8_t *data, uint8_t n);

/* COBS-encode n bytes (n < 254) into out; returns the encoded length (n + 1). No delimiter. */
uint8_t proto_cobs_encode(const uint8_t *in, uint8_t n, uint8_t *out);
/* COBS-decode a chunk (no delimiter, n <= PROTO_MAX_ENCODED) into out (>= n - 1 bytes).
 * Returns PROTO_OK with *out_n set, or PROTO_BAD_COBS. */
uint8_t proto_cobs_decode(const uint8_t *in, uint8_t n, uint8_t *out, uint8_t *out_n);

/* type|seq|payload|crc into body (>= PROTO_MAX_BODY); returns its length, 0 on a bad field. */
uint8_t proto_encode_body(const proto_frame_t *f, uint8_t *body);
/* COBS(body) 0x00 into wire (>= PROTO_MAX_WIRE); returns its length, 0 on a bad field. */
uint8_t proto_encode(const proto_frame_t *f, uint8_t *wire);

/* Check and parse one un-stuffed body. Once the CRC, type and length are good, f->type and
 * f->seq are filled even when a field is bad (PROTO_BAD_VALUE): the follower obeys a STOP
 * whose only fault is an unknown reason (f->u.stop_reason then holds the raw byte). */
uint8_t proto_decode_body(const uint8_t *body, uint8_t n, uint8_t dir, proto_frame_t *f);
/* The same for a chunk taken from between two delimiters (length limit and COBS first). */
uint8_t proto_decode_chunk(const uint8_t *chunk, uint8_t n, uint8_t dir, proto_frame_t *f);

void proto_rx_init(proto_rx_t *rx);
/* Feed one byte. Returns PROTO_RX_NONE, or a proto_result when a chunk ended (a delimiter
 * after a non-empty chunk) or a run overflowed (PROTO_OVERFLOW, once per run). */
uint8_t proto_rx_byte(proto_rx_t *rx, uint8_t byte, uint8_t dir, proto_frame_t *f);

/* Signed new - old modulo 2^16. */
static inline int16_t proto_seq_delta(uint16_t new_seq, uint16_t old_seq)
{
    return (int16_t)(uint16_t)(new_seq - old_seq);
}

#endif /* LFR_PROTOCOL_H */
