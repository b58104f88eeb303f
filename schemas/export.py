"""Export the JSON Schemas of every wire model to ``schemas/json/``.

Run ``python -m schemas.export`` after changing a model; a contract test fails while the
committed files differ from the models.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from schemas.messages import MESSAGE_MODELS

JSON_DIR = Path(__file__).resolve().parent / "json"


def render_schemas() -> dict[str, str]:
    """File name → JSON text for every model, deterministic."""
    return {
        f"{model.__name__}.json": json.dumps(model.model_json_schema(), indent=2, sort_keys=True)
        + "\n"
        for model in MESSAGE_MODELS
    }


def main() -> int:
    JSON_DIR.mkdir(exist_ok=True)
    rendered = render_schemas()
    for stale in JSON_DIR.glob("*.json"):
        if stale.name not in rendered:
            stale.unlink()
    for name, text in rendered.items():
        (JSON_DIR / name).write_text(text, encoding="utf-8")
    print(f"wrote {len(rendered)} schemas to {JSON_DIR}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
