"""Turn firmware/vectors.json into a C header for the host-native tests (build step only).

Usage: python3 vectors_to_c.py vectors.json out.h. Standard library only (the firmware build
must not need the project's venv). vectors.json stays the one source of truth; the header is
generated into the build directory and never committed.
"""

from __future__ import annotations

import json
import sys
from typing import Any

REASONS = {
    None: "PROTO_OK",
    "bad_cobs": "PROTO_BAD_COBS",
    "bad_crc": "PROTO_BAD_CRC",
    "bad_length": "PROTO_BAD_LENGTH",
    "unknown_type": "PROTO_UNKNOWN_TYPE",
    "bad_value": "PROTO_BAD_VALUE",
    "overflow": "PROTO_OVERFLOW",
}


def c_bytes(hexstr: str) -> str:
    data = bytes.fromhex(hexstr)
    return "{" + ", ".join(f"0x{b:02x}" for b in data) + "}" if data else "{0}"


def c_float(v: float) -> str:
    return repr(float(v)) + "f"


def frame_init(f: dict[str, Any]) -> str:
    k, v = f["kind"], f["fields"]
    if k == "motion":
        u = (
            f".u.motion = {{{c_float(v['left_wheel_mm_s'])}, {c_float(v['right_wheel_mm_s'])}, "
            f"{c_float(v['lift_mm_s'])}, {c_float(v['arm_mm_s'])}, {v['outrigger']}, {v['flags']}}}"
        )
    elif k == "stop":
        u = f".u.stop_reason = {v['reason']}"
    elif k == "ready":
        u = f".u.ready_version = {v['protocol_version']}"
    else:
        r, s = v["ranges_mm"], v["range_status"]
        u = (
            f".u.telemetry = {{{{{r[0]}, {r[1]}, {r[2]}, {r[3]}}}, "
            f"{{{s[0]}, {s[1]}, {s[2]}, {s[3]}}}, "
            f"{c_float(v['left_wheel_mm_s'])}, {c_float(v['right_wheel_mm_s'])}, "
            f"{c_float(v['lift_position_mm'])}, {c_float(v['arm_position_mm'])}, "
            f"{v['outrigger']}, 0x{v['faults']:04x}, {v['uptime_ms']}u, {v['last_command_seq']}}}"
        )
    return f"{{.type = 0x{f['type']:02x}, .seq = {f['seq']}, {u}}}"


def expected_list(names: list[str], index: dict[str, int], seqs: dict[str, int]) -> str:
    items = []
    for n in names:
        if n.startswith("stop_emergency_"):
            items.append(f"{{-1, 0x02, 0x{int(n.rsplit('_', 1)[1], 16):04x}}}")
        else:
            items.append(f"{{{index[n]}, 0, {seqs[n]}}}")
    return "{" + ", ".join(items) + "}" if items else "{{0, 0, 0}}"


def counts(rej: dict[str, int]) -> str:
    c = [0] * 7
    for k, v in rej.items():
        c[list(REASONS).index(k)] = v
    return "{" + ", ".join(map(str, c)) + "}"


def main(src: str, dst: str) -> int:
    with open(src) as fh:
        v = json.load(fh)
    out = [
        "/* generated from vectors.json by tools/vectors_to_c.py: do not edit */",
        "#include <stdint.h>",
        '#include "protocol.h"',
        "typedef struct { const char *name; proto_frame_t frame; uint8_t body_len; "
        "uint8_t body[64]; uint8_t wire_len; uint8_t wire[72]; } vec_frame_t;",
        "typedef struct { const char *name; uint8_t wire_len; uint8_t wire[80]; "
        "uint8_t host_reason; uint8_t follower_reason; } vec_reject_t;",
        "typedef struct { int index; uint8_t type; uint16_t seq; } vec_expect_t;",
        "typedef struct { const char *name; uint16_t wire_len; uint8_t wire[400]; "
        "uint8_t host_n; vec_expect_t host[4]; uint16_t host_rej[7]; "
        "uint8_t fol_n; vec_expect_t fol[4]; uint16_t fol_rej[7]; } vec_stream_t;",
        f"#define VEC_CRC_CHECK 0x{v['crc_check']['crc']:04x}",
    ]
    index = {f["name"]: i for i, f in enumerate(v["frames"])}
    seqs = {f["name"]: f["seq"] for f in v["frames"]}
    out.append(f"#define VEC_FRAME_COUNT {len(v['frames'])}")
    out.append("static const vec_frame_t vec_frames[] = {")
    for f in v["frames"]:
        nb, nw = len(f["body"]) // 2, len(f["wire"]) // 2
        out.append(
            f'  {{"{f["name"]}", {frame_init(f)}, {nb}, {c_bytes(f["body"])}, {nw}, '
            f"{c_bytes(f['wire'])}}},"
        )
    out.append("};")
    out.append(f"#define VEC_REJECT_COUNT {len(v['rejected'])}")
    out.append("static const vec_reject_t vec_rejects[] = {")
    for r in v["rejected"]:
        out.append(
            f'  {{"{r["name"]}", {len(r["wire"]) // 2}, {c_bytes(r["wire"])}, '
            f"{REASONS[r['host_reason']]}, {REASONS[r['follower_reason']]}}},"
        )
    out.append("};")
    out.append(f"#define VEC_STREAM_COUNT {len(v['streams'])}")
    out.append("static const vec_stream_t vec_streams[] = {")
    for s in v["streams"]:
        h, fo = s["host"], s["follower"]
        assert len(s["wire"]) // 2 <= 400 and len(h["frames"]) <= 4 and len(fo["frames"]) <= 4
        out.append(
            f'  {{"{s["name"]}", {len(s["wire"]) // 2}, {c_bytes(s["wire"])}, '
            f"{len(h['frames'])}, {expected_list(h['frames'], index, seqs)}, "
            f"{counts(h['rejected'])}, {len(fo['frames'])}, "
            f"{expected_list(fo['frames'], index, seqs)}, {counts(fo['rejected'])}}},"
        )
    out.append("};")
    with open(dst, "w") as fh:
        fh.write("\n".join(out) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1], sys.argv[2]))
