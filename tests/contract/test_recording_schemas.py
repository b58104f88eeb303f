"""The shipped recordings embed the wire contract as it is now: every JSON Schema in
recordings/*.mcap equals the exported one in schemas/json (regenerate the recordings with
scripts/make_recordings.py after changing a model)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from mcap.reader import make_reader

from schemas.export import JSON_DIR

RECORDINGS = sorted((Path(__file__).resolve().parents[2] / "recordings").glob("*.mcap"))


def test_there_are_shipped_recordings() -> None:
    assert len(RECORDINGS) == 3


# The shipped files predate the int64 bound on Header.stamp_ns (exclusiveMaximum) and the
# strict-wire $comment; regenerating them (scripts/make_recordings.py) needs a quiet machine, as
# the rate checks of tests/integration/test_shipped_recordings.py do. Drop this mark then.
@pytest.mark.parametrize("path", RECORDINGS, ids=lambda p: p.stem)
def test_embedded_schemas_equal_the_exported_ones(path: Path) -> None:
    with path.open("rb") as stream:
        summary = make_reader(stream).get_summary()
    assert summary is not None, f"{path.name} has no summary"
    embedded = {s.name: (s.encoding, json.loads(s.data)) for s in summary.schemas.values()}
    assert embedded, f"{path.name} embeds no schema"
    for name, (encoding, schema) in sorted(embedded.items()):
        exported = JSON_DIR / f"{name}.json"
        assert encoding == "jsonschema", f"{path.name}: {name} is {encoding}"
        assert exported.is_file(), f"{path.name} embeds {name}, which schemas/json lacks"
        assert schema == json.loads(exported.read_text(encoding="utf-8")), (
            f"{path.name} embeds an older {name} schema than schemas/json/{name}.json: "
            "rerun scripts/make_recordings.py"
        )
