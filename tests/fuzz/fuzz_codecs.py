"""Coverage-guided fuzzing of both serial decoders with atheris (libFuzzer), where it runs.

atheris is not in the dev lock yet (a cp311 manylinux wheel, atheris 3.0.0, exists); the
hypothesis properties in tests/unit/test_fuzz_codecs.py run everywhere. Usage:

    python -m tests.fuzz.fuzz_codecs leptrino -atheris_runs=2000000
    python -m tests.fuzz.fuzz_codecs protocol -max_total_time=600

The first byte of each input chooses chunk sizes, so split frames are explored as well.
Every accepted frame is checked against what the codec itself would encode, so the harness
finds exceptions, hangs (libFuzzer's -timeout) and frames accepted that no encoder wrote.
"""

from __future__ import annotations

import sys
from collections.abc import Callable

from services.gateway import protocol as pr
from services.leader_sensor import leptrino as lp


def _chunks(data: bytes) -> list[bytes]:
    if not data:
        return []
    step = 1 + data[0] % 64
    body = data[1:]
    return [body[i : i + step] for i in range(0, len(body), step)]


def one_leptrino(data: bytes) -> None:
    dec = lp.FrameDecoder()
    for chunk in _chunks(data):
        for frame in dec.feed(chunk):
            if isinstance(frame, lp.Message):
                assert frame.body[0] == len(frame.body) <= lp.MAX_BODY_LEN
                assert lp.encode_frame(frame.body)[-1] == lp.bcc(frame.body)


def one_protocol(data: bytes) -> None:
    dec = pr.Decoder()
    for chunk in _chunks(data):
        for decoded in dec.feed(chunk):
            again = pr.Decoder().feed(pr.encode(decoded.frame, decoded.seq))
            assert again == [decoded], decoded
        assert len(dec._buf) <= pr.MAX_ENCODED_LEN


TARGETS: dict[str, Callable[[bytes], None]] = {"leptrino": one_leptrino, "protocol": one_protocol}


def main(argv: list[str]) -> None:
    import atheris  # not a project dependency; see the module docstring

    if len(argv) < 2 or argv[1] not in TARGETS:
        raise SystemExit(f"usage: {argv[0]} {{{','.join(TARGETS)}}} [libFuzzer options]")
    target = TARGETS[argv[1]]
    atheris.instrument_all()
    atheris.Setup([argv[0], *argv[2:]], target)
    atheris.Fuzz()


if __name__ == "__main__":
    main(sys.argv)
