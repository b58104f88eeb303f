"""Fuzzing both serial codecs beyond their own test files (bad input, docs/reliability.md).

tests/unit/test_leptrino_codec.py and tests/unit/test_protocol.py already cover random bytes,
single-byte and bit corruption, garbage without DLE, random chunking and buffer bounds.
Added here:

* cross-codec garbage: the other protocol's frames on the line (a miswired port, a
  firmware talking the wrong protocol), with arbitrary bytes, DLE included, for Leptrino;
* splices: the head of one valid frame glued to the tail of another (bytes lost on USB);
* long runs: thousands of frames with mixed faults, fed in random chunks;
* linear time: pathological streams (all DLE, repeated frame starts, no delimiter) cost the
  same per byte at 1 MB as at 0.25 MB, so no input can make ``feed`` hang.

Limits of the Leptrino check byte, measured here and stated in docs/reliability.md: the BCC
is an XOR, so a splice whose two halves agree in XOR (about 1 in 256 when the length bytes
match) is accepted. CRC-16 makes the follower protocol's figure about 1 in 65,536.
"""

from __future__ import annotations

import random
import time
from typing import TypeVar

from hypothesis import given, settings
from hypothesis import strategies as st

from services.gateway import protocol as pr
from services.leader_sensor import leptrino as lp

int16 = st.integers(-32768, 32767)
counts = st.tuples(int16, int16, int16, int16, int16, int16)
lp_bodies = st.builds(lambda c, s: lp.encode_data_body(c, s), counts, st.integers(0, 255))
f32 = st.floats(-10_000, 10_000, width=32, allow_nan=False)
pr_frames = st.one_of(
    st.builds(
        pr.MotionFrame,
        f32,
        f32,
        f32,
        f32,
        st.sampled_from(pr.Outrigger),
        st.just(pr.CommandFlags.NONE),
    ),
    st.builds(pr.StopFrame, st.sampled_from(pr.StopReason)),
    st.builds(pr.ReadyFrame, st.integers(0, 255)),
)
pr_wires = st.tuples(pr_frames, st.integers(0, 0xFFFF)).map(lambda fs: pr.encode(*fs))
lp_wires = lp_bodies.map(lp.encode_frame)
T = TypeVar("T")


def _counts(rng: random.Random, lo: int, hi: int) -> lp.Counts:
    a, b, c, d, e, f = (rng.randint(lo, hi) for _ in range(6))
    return (a, b, c, d, e, f)


GOOD_BODY = lp.encode_data_body((7, 8, 9, 10, 11, 12))


def _chunked(data: bytes, sizes: list[int]) -> list[bytes]:
    out, pos = [], 0
    for size in sizes:
        out.append(data[pos : pos + size])
        pos += size
    return [*out, data[pos:]]


def _lp_feed(chunks: list[bytes]) -> list[bytes]:
    dec = lp.FrameDecoder()
    return [f.body for c in chunks for f in dec.feed(c) if isinstance(f, lp.Message)]


def _is_subsequence(small: list[T], big: list[T]) -> bool:
    it = iter(big)
    return all(any(x == y for y in it) for x in small)


# --------------------------------------------------------------------------- Leptrino


@settings(max_examples=80, deadline=None, derandomize=True)
@given(
    st.lists(st.tuples(st.binary(max_size=60) | pr_wires, lp_bodies), min_size=1, max_size=10),
    st.lists(st.integers(1, 50), max_size=30),
)
def test_leptrino_resyncs_within_two_frames_after_any_garbage(
    parts: list[tuple[bytes, bytes]], sizes: list[int]
) -> None:
    """Garbage (DLE included, or follower frames) before a frame costs at most that frame and
    the next; every frame from the second clean one on arrives. Nothing unsent is accepted."""
    wire = b"".join(g + lp.encode_frame(b) for g, b in parts)
    got = _lp_feed(_chunked(wire, sizes))
    assert set(got) <= {b for _, b in parts}
    safe = [
        b
        for i, (g, b) in enumerate(parts)
        if not g and all(not parts[j][0] for j in range(max(0, i - 1), i))
    ]
    assert _is_subsequence(safe, got)


def _body_with_bcc(value: int) -> bytes:
    fx = next(c for c in range(10_000) if lp.bcc(lp.encode_data_body((c, 0, 0, 0, 0, 0))) == value)
    return lp.encode_data_body((fx, 0, 0, 0, 0, 0))


def test_leptrino_stray_dle_costs_no_frame() -> None:
    """A stray DLE outside a frame is dropped alone: the decoder stays ready for DLE STX, so
    even a following frame whose BCC is 0x10 (it ends in DLE) and the next are both kept."""
    a, b, c = _body_with_bcc(0x10), lp.encode_data_body((1, 2, 3, 4, 5, 6)), GOOD_BODY
    got = _lp_feed([b"\x10" + lp.encode_frame(a) + lp.encode_frame(b) + lp.encode_frame(c)])
    assert got == [a, b, c]


@settings(max_examples=100, deadline=None, derandomize=True)
@given(st.lists(lp_bodies, min_size=2, max_size=6), st.data())
def test_leptrino_splices_never_raise_and_later_frames_survive(
    bodies: list[bytes], data: st.DataObject
) -> None:
    wires = [lp.encode_frame(b) for b in bodies]
    a, b = data.draw(st.integers(0, len(wires) - 1)), data.draw(st.integers(0, len(wires) - 1))
    cut_a = data.draw(st.integers(1, len(wires[a]) - 1))
    cut_b = data.draw(st.integers(1, len(wires[b]) - 1))
    splice = wires[a][:cut_a] + wires[b][cut_b:]
    got = _lp_feed([splice, *wires])
    assert _is_subsequence(bodies[1:], got)  # the frame right after the splice may be lost


def test_leptrino_splice_false_accept_rate_is_the_xor_bcc_limit() -> None:
    """Measured: glued halves of two data frames pass BCC and length about 1 time in 256."""
    rng = random.Random(7)
    trials, accepted = 20_000, 0
    for _ in range(trials):
        a, b = (lp.encode_data_body(_counts(rng, -2000, 2000)) for _ in range(2))
        wa, wb = lp.encode_frame(a), lp.encode_frame(b)
        cut = rng.randint(3, min(len(wa), len(wb)) - 2)
        got = _lp_feed([wa[:cut] + wb[cut:]])
        accepted += bool(got) and got[0] not in (a, b)
    rate = accepted / trials
    print(f"leptrino splice false-accept rate: {rate:.4%} ({accepted}/{trials})")
    assert 0 < rate < 0.01  # theory 1/256 = 0.39 %; zero would mean the splices were no test


# --------------------------------------------------------------------------- follower protocol


def _pr_feed(chunks: list[bytes]) -> list[pr.Decoded]:
    dec = pr.Decoder()
    return [d for c in chunks for d in dec.feed(c)]


@settings(max_examples=80, deadline=None, derandomize=True)
@given(
    st.lists(
        st.tuples(st.lists(lp_wires, max_size=3), pr_frames, st.integers(0, 0xFFFF)),
        min_size=1,
        max_size=10,
    ),
    st.lists(st.integers(1, 50), max_size=30),
)
def test_protocol_rejects_leptrino_traffic_and_keeps_every_delimited_frame(
    parts: list[tuple[list[bytes], pr.Frame, int]], sizes: list[int]
) -> None:
    """Leptrino frames between ours: the one each burst is glued to may go, no other."""
    wire = b"".join(b"".join(g) + pr.encode(f, s) for g, f, s in parts)
    got = _pr_feed(_chunked(wire, sizes))
    sent = [pr.Decoded(s, f) for _, f, s in parts]
    assert all(d in sent for d in got)
    clean = [pr.Decoded(s, f) for i, (g, f, s) in enumerate(parts) if not g]
    assert _is_subsequence(clean, got)


@settings(max_examples=100, deadline=None, derandomize=True)
@given(st.lists(st.tuples(pr_frames, st.integers(0, 0xFFFF)), min_size=2, max_size=6), st.data())
def test_protocol_splices_are_rejected(
    sent: list[tuple[pr.Frame, int]], data: st.DataObject
) -> None:
    wires = [pr.encode(f, s) for f, s in sent]
    a, b = data.draw(st.integers(0, len(wires) - 1)), data.draw(st.integers(0, len(wires) - 1))
    cut_a = data.draw(st.integers(1, len(wires[a]) - 1))  # keep a's head, drop its delimiter
    cut_b = data.draw(st.integers(0, len(wires[b]) - 2))
    splice = wires[a][:cut_a] + wires[b][cut_b:]
    got = _pr_feed([splice, *wires])
    expected = [pr.Decoded(s, f) for f, s in sent]
    spliced_is_a_sent_frame = splice in wires
    assert all(d in expected for d in got) or spliced_is_a_sent_frame
    assert _is_subsequence(expected, got)  # the splice's delimiter ends it: nothing else lost


def test_protocol_long_run_with_mixed_faults() -> None:
    """5,000 frames, one in five damaged (bit flip, lost byte, lost tail with its delimiter,
    garbage before it), fed in random chunks: no damaged frame is accepted, and an intact
    frame is lost only when the damaged one before it lost its delimiter."""
    rng = random.Random(11)
    wire, sent, must_arrive, glued = bytearray(), {}, [], False
    for seq in range(5_000):
        frame = pr.MotionFrame(
            rng.uniform(-500, 500),
            rng.uniform(-500, 500),
            0.0,
            0.0,
            pr.Outrigger.HOLD,
            pr.CommandFlags.NONE,
        )
        raw = bytearray(pr.encode(frame, seq))
        fault = rng.randrange(4) if rng.random() < 0.2 else None
        if fault == 0:
            raw[rng.randrange(len(raw) - 1)] ^= 1 << rng.randrange(8)
        elif fault == 1:
            del raw[rng.randrange(len(raw) - 1)]
        elif fault == 2:
            raw = raw[: rng.randrange(1, len(raw) - 1)]
        elif fault == 3:
            raw = bytearray(rng.randbytes(rng.randrange(1, 100))) + b"\x00" + raw
        if fault in (None, 3):
            sent[seq] = pr.decode_chunk(pr.encode(frame, seq)[:-1])  # speeds as binary32
            if not glued:
                must_arrive.append(sent[seq])
        glued = fault == 2
        wire += raw
    dec, got, pos = pr.Decoder(), [], 0
    while pos < len(wire):
        size = rng.randint(1, 300)
        got += dec.feed(bytes(wire[pos : pos + size]))
        pos += size
    assert all(sent.get(d.seq) == d for d in got)
    assert _is_subsequence(must_arrive, got)


def test_leptrino_long_run_with_mixed_faults() -> None:
    """5,000 data frames, one in five damaged, random chunks: every intact frame after a
    clean one arrives, nothing arrives that was not sent (single-byte faults only)."""
    rng = random.Random(13)
    wire, expected, previous_ok = bytearray(), [], True
    bodies = []
    for _ in range(5_000):
        body = lp.encode_data_body(_counts(rng, -32000, 32000), rng.choice((0, 4)))
        bodies.append(body)
        raw = bytearray(lp.encode_frame(body))
        damaged = rng.random() < 0.2
        if damaged:
            raw[rng.randrange(len(raw))] ^= rng.randint(1, 255)
        elif previous_ok:
            expected.append(body)
        previous_ok = not damaged
        wire += raw
    sizes = [rng.randint(1, 300) for _ in range(len(wire) // 150 + 1)]
    got = _lp_feed(_chunked(bytes(wire), sizes))
    assert set(got) <= set(bodies)
    assert _is_subsequence(expected, got)


# --------------------------------------------------------------------------- no hang


PATHOLOGICAL = {
    "all_dle": b"\x10",
    "frame_starts": b"\x10\x02",
    "stuffed_dle_in_body": b"\x10\x02" + b"\x10\x10" * 63,
    "zeros": b"\x00",
    "no_delimiter": b"\x01",
    "max_cobs": b"\xff",
}


def _seconds_per_byte(feed: type, unit: bytes, size: int) -> float:
    data = (unit * (size // len(unit) + 1))[:size]
    dec = feed()
    start = time.perf_counter()
    for i in range(0, size, 4096):
        dec.feed(data[i : i + 4096])
    return (time.perf_counter() - start) / size


def test_feed_time_is_linear_on_pathological_streams() -> None:
    """Cost per byte at 400 kB within 5x of that at 25 kB for both decoders: no hang.

    Quadratic work would make the ratio 16; 5 leaves room for a loaded machine's noise."""
    for name, unit in PATHOLOGICAL.items():
        for decoder in (lp.FrameDecoder, pr.Decoder):
            small = min(_seconds_per_byte(decoder, unit, 25_000) for _ in range(5))
            large = min(_seconds_per_byte(decoder, unit, 400_000) for _ in range(2))
            assert large < 5 * small + 1e-8, (name, decoder.__name__, small, large)
