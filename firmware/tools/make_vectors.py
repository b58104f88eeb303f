"""Write firmware/vectors.json, the golden vectors of the serial protocol (docs/protocol.md).

Run after a deliberate protocol change only: ``.venv/bin/python firmware/tools/make_vectors.py``.
The file is committed and is the one source of truth: tests/unit/test_protocol.py checks the
Python codec against it, and the firmware's host-native tests check the C codec against it
(firmware/tools/vectors_to_c.py turns it into a C header at build time). The bodies are built
here by hand with struct (not with the codec under test), so a codec regression shows as a diff.
"""

from __future__ import annotations

import binascii
import json
import struct
import sys
from pathlib import Path
from typing import Any

OUT = Path(__file__).resolve().parents[1] / "vectors.json"


def crc(data: bytes) -> bytes:
    return struct.pack("<H", binascii.crc_hqx(data, 0xFFFF))


def cobs(data: bytes) -> bytes:
    """COBS for bodies under 254 bytes (all of ours)."""
    return b"".join(bytes([len(c) + 1]) + c for c in data.split(b"\x00"))


def body_of(kind: str, seq: int, f: dict[str, Any]) -> bytes:
    if kind == "motion":
        data = struct.pack(
            "<BHffffBB",
            0x01,
            seq,
            f["left_wheel_mm_s"],
            f["right_wheel_mm_s"],
            f["lift_mm_s"],
            f["arm_mm_s"],
            f["outrigger"],
            f["flags"],
        )
    elif kind == "stop":
        data = struct.pack("<BHB", 0x02, seq, f["reason"])
    elif kind == "ready":
        data = struct.pack("<BHB", 0x82, seq, f["protocol_version"])
    else:
        data = struct.pack(
            "<BH4H4BffffBHIH",
            0x81,
            seq,
            *f["ranges_mm"],
            *f["range_status"],
            f["left_wheel_mm_s"],
            f["right_wheel_mm_s"],
            f["lift_position_mm"],
            f["arm_position_mm"],
            f["outrigger"],
            f["faults"],
            f["uptime_ms"],
            f["last_command_seq"],
        )
    return data + crc(data)


def motion(l: float, r: float, lift: float, arm: float, o: int = 0, fl: int = 0) -> dict[str, Any]:  # noqa: E741
    return {
        "left_wheel_mm_s": l,
        "right_wheel_mm_s": r,
        "lift_mm_s": lift,
        "arm_mm_s": arm,
        "outrigger": o,
        "flags": fl,
    }


def telemetry(**kw: Any) -> dict[str, Any]:
    base: dict[str, Any] = {
        "ranges_mm": [0, 0, 0, 0],
        "range_status": [0, 0, 0, 0],
        "left_wheel_mm_s": 0.0,
        "right_wheel_mm_s": 0.0,
        "lift_position_mm": 0.0,
        "arm_position_mm": 0.0,
        "outrigger": 0,
        "faults": 0,
        "uptime_ms": 0,
        "last_command_seq": 0,
    }
    base.update(kw)
    return base


# Floats are exact binary32 values so that JSON, Python and C agree bit for bit.
FRAMES: list[tuple[str, str, int, dict[str, Any]]] = [
    ("motion_golden", "motion", 0x1234, motion(250.0, -250.0, 10.5, 0.0, 2, 0)),
    ("motion_zero_seq0", "motion", 0, motion(0.0, 0.0, 0.0, 0.0)),
    ("motion_estop_clear", "motion", 0xFFFF, motion(-1000.0, 1000.0, -40.0, 30.0, 1, 3)),
    ("motion_limits", "motion", 0x00FF, motion(10000.0, -10000.0, 0.125, -0.5, 0, 2)),
    ("stop_golden", "stop", 0x1234, {"reason": 1}),
    ("stop_requested", "stop", 1, {"reason": 0}),
    ("stop_emergency", "stop", 0x0100, {"reason": 2}),
    ("stop_shutdown", "stop", 0xFFFE, {"reason": 3}),
    ("ready_golden", "ready", 0, {"protocol_version": 1}),
    (
        "telemetry_golden",
        "telemetry",
        0x1234,
        telemetry(
            ranges_mm=[350, 8190, 1200, 65535],
            range_status=[0, 2, 0, 4],
            left_wheel_mm_s=249.5,
            right_wheel_mm_s=-250.0,
            lift_position_mm=120.0,
            arm_position_mm=3.5,
            outrigger=2,
            faults=0x0001,
            uptime_ms=123456,
            last_command_seq=7,
        ),
    ),
    (
        "telemetry_boot",
        "telemetry",
        1,
        telemetry(
            ranges_mm=[65535, 65535, 8191, 8190],
            range_status=[5, 5, 2, 2],
            faults=0x0841,
            last_command_seq=0xFFFF,
        ),
    ),
    (
        "telemetry_reset_bits",
        "telemetry",
        0xABCD,
        telemetry(
            ranges_mm=[1, 2, 3, 4],
            range_status=[0, 1, 3, 255],
            left_wheel_mm_s=-0.25,
            right_wheel_mm_s=1000.0,
            lift_position_mm=300.0,
            arm_position_mm=-2.0,
            outrigger=3,
            faults=0x0FFF,
            uptime_ms=0xFFFFFFFF,
            last_command_seq=0x8000,
        ),
    ),
]

TYPES = {"motion": 0x01, "stop": 0x02, "telemetry": 0x81, "ready": 0x82}


def wire_of(body: bytes) -> bytes:
    return cobs(body) + b"\x00"


def raw_chunk(data: bytes) -> bytes:
    """A chunk built from raw data with a valid CRC appended."""
    return wire_of(data + crc(data))


def rejected() -> list[dict[str, Any]]:
    good = wire_of(body_of("motion", 5, motion(1.0, 1.0, 0.0, 0.0)))
    flipped = bytearray(good)
    flipped[6] ^= 0x01  # a float byte: the CRC catches it
    nan = float("nan")
    cases: list[tuple[str, bytes, str, str]] = [
        ("cobs_overrun", bytes([0x05, 0x01, 0x02, 0x00]), "bad_cobs", "bad_cobs"),
        ("cobs_code_past_end", bytes([0x02, 0x01, 0x05, 0x01, 0x00]), "bad_cobs", "bad_cobs"),
        ("crc_flip", bytes(flipped), "bad_crc", "bad_crc"),
        ("short_body", wire_of(b"\x01\x02\x03\x04"), "bad_length", "bad_length"),
        (
            "motion_payload_17",
            raw_chunk(struct.pack("<BH", 1, 9) + bytes(17)),
            "bad_length",
            "bad_length",
        ),
        ("stop_payload_2", raw_chunk(struct.pack("<BHBB", 2, 9, 0, 0)), "bad_length", "bad_length"),
        (
            "unknown_type_03",
            raw_chunk(struct.pack("<BHB", 3, 9, 0)),
            "unknown_type",
            "unknown_type",
        ),
        (
            "motion_outrigger_3",
            raw_chunk(struct.pack("<BHffffBB", 1, 9, 0, 0, 0, 0, 3, 0)),
            "bad_value",
            "bad_value",
        ),
        (
            "motion_reserved_flag",
            raw_chunk(struct.pack("<BHffffBB", 1, 9, 0, 0, 0, 0, 0, 4)),
            "bad_value",
            "bad_value",
        ),
        (
            "motion_nan",
            raw_chunk(struct.pack("<BHffffBB", 1, 9, nan, 0, 0, 0, 0, 0)),
            "bad_value",
            "bad_value",
        ),
        (
            "motion_inf",
            raw_chunk(struct.pack("<BHffffBB", 1, 9, 0, 0, 0, float("-inf"), 0, 0)),
            "bad_value",
            "bad_value",
        ),
        (
            "motion_over_10000",
            raw_chunk(struct.pack("<BHffffBB", 1, 9, 0, 10000.001, 0, 0, 0, 0)),
            "bad_value",
            "bad_value",
        ),
        ("stop_reason_4", raw_chunk(struct.pack("<BHB", 2, 9, 4)), "bad_value", "bad_value"),
        (
            "telemetry_reserved_fault",
            wire_of(body_of("telemetry", 3, telemetry(faults=0x1000))),
            "bad_value",
            "unknown_type",
        ),
        (
            "telemetry_outrigger_4",
            wire_of(body_of("telemetry", 3, telemetry(outrigger=4))),
            "bad_value",
            "unknown_type",
        ),
        (
            "ready_wrong_direction",
            wire_of(body_of("ready", 0, {"protocol_version": 1})),
            None,
            "unknown_type",
        ),  # type: ignore[list-item]
        ("overflow_65", bytes([0x41]) * 65 + b"\x00", "overflow", "overflow"),
    ]
    return [
        {"name": n, "wire": w.hex(), "host_reason": h, "follower_reason": fo}
        for n, w, h, fo in cases
    ]


def streams(frames: dict[str, bytes]) -> list[dict[str, Any]]:
    """Byte streams with what the host decoder and the follower receiver must make of them."""
    m, s, t = frames["motion_golden"], frames["stop_golden"], frames["telemetry_golden"]
    overrun = bytes([0x42]) * 100
    out = []

    def add(
        name: str,
        data: bytes,
        host: list[str],
        host_rej: dict[str, int],
        fol: list[str],
        fol_rej: dict[str, int],
    ) -> None:
        out.append(
            {
                "name": name,
                "wire": data.hex(),
                "host": {"frames": host, "rejected": host_rej},
                "follower": {"frames": fol, "rejected": fol_rej},
            }
        )

    add(
        "two_frames_and_empty",
        b"\x00" + m + b"\x00\x00" + s,
        ["motion_golden", "stop_golden"],
        {},
        ["motion_golden", "stop_golden"],
        {},
    )
    add("garbage_then_frame", bytes([0x40, 0x37]) + m, [], {"bad_cobs": 1}, [], {"bad_cobs": 1})
    # the garbage has no delimiter, so it merges with the frame into one bad chunk; the next
    # frame is received: resynchronisation within one frame
    add(
        "garbage_frame_frame",
        bytes([0x13, 0x37]) + m + s,
        ["stop_golden"],
        {"bad_crc": 1},
        ["stop_golden"],
        {"bad_crc": 1},
    )
    add(
        "overflow_then_frame",
        overrun + b"\x00" + m,
        ["motion_golden"],
        {"overflow": 1},
        ["motion_golden"],
        {"overflow": 1},
    )
    add("overflow_long_run_counted_once", overrun * 3 + m, [], {"overflow": 1}, [], {"overflow": 1})
    add(
        "telemetry_both_directions",
        t + m,
        ["telemetry_golden", "motion_golden"],
        {},
        ["motion_golden"],
        {"unknown_type": 1},
    )
    add(
        "bad_stop_is_obeyed_by_follower",
        raw_chunk(struct.pack("<BHB", 2, 0x0042, 9)) + m,
        ["motion_golden"],
        {"bad_value": 1},
        ["stop_emergency_0042", "motion_golden"],
        {"bad_value": 1},
    )
    return out


def main() -> int:
    frames_out = []
    wires: dict[str, bytes] = {}
    for name, kind, seq, f in FRAMES:
        body = body_of(kind, seq, f)
        wire = wire_of(body)
        assert len(wire) <= 64 + 1
        wires[name] = wire
        frames_out.append(
            {
                "name": name,
                "kind": kind,
                "type": TYPES[kind],
                "seq": seq,
                "fields": f,
                "body": body.hex(),
                "wire": wire.hex(),
            }
        )
    doc = {
        "description": "Golden vectors of the lfr host<->follower serial protocol version 1 "
        "(docs/protocol.md). wire = COBS(body) + 00. rejected: chunks and the reject reason of "
        "the host decoder (null: accepted) and of the follower's receiver. streams: byte "
        "streams with the frames (by name) and reject counts each receiver yields. "
        "stop_emergency_<seq hex> names the STOP(emergency) a follower obeys for a STOP with "
        "an unknown reason.",
        "protocol_version": 1,
        "crc_check": {"ascii": "123456789", "crc": 0x29B1},
        "frames": frames_out,
        "rejected": rejected(),
        "streams": streams(wires),
    }
    OUT.write_text(json.dumps(doc, indent=1) + "\n")
    print(f"wrote {OUT}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
