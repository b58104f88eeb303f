"""The import contracts (pyproject.toml, run by ``lint-imports`` in ``make lint``) know every shell.

The contracts name the shells by pattern (``services.*.service``, ``services.*.__main__``) plus
the few that fit no pattern (``replay/cli.py``, ``*_service.py``). A new ``*_service.py`` that
is not added would count as a core, and the contracts would refuse its (legitimate) imports of
the shell kit, or worse, a shell missing from the protected list could be imported by a core
unnoticed. So: every shell file in the tree matches the shell list, and every contract that
lists shells lists the same ones.
"""

from __future__ import annotations

import re
import tomllib
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[2]
SHELL_CONTRACT = "a shell is imported only by shells: no core and no tool imports one"


def _contracts() -> list[dict[str, Any]]:
    config = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    contracts: list[dict[str, Any]] = config["tool"]["importlinter"]["contracts"]
    return contracts


def _shell_list() -> list[str]:
    (shells,) = [c for c in _contracts() if c["name"] == SHELL_CONTRACT]
    expressions: list[str] = shells["protected_modules"]
    return expressions


def _matches(module: str, expression: str) -> bool:
    pattern = r"\.".join(
        "[^.]+" if part == "*" else re.escape(part) for part in expression.split(".")
    )
    return re.fullmatch(pattern, module) is not None


def _shell_modules() -> list[str]:
    files = [
        p
        for p in (ROOT / "services").rglob("*.py")
        if p.name in ("service.py", "__main__.py") or p.name.endswith("_service.py")
    ]
    files.append(ROOT / "services" / "replay" / "cli.py")
    return sorted(".".join(p.relative_to(ROOT).with_suffix("").parts) for p in files)


def test_every_shell_file_is_in_the_contracts_shell_list() -> None:
    shells = _shell_list()
    missing = [m for m in _shell_modules() if not any(_matches(m, e) for e in shells)]
    assert not missing, f"add these shells to pyproject.toml's import contracts: {missing}"


def test_every_contract_that_lists_shells_lists_the_same_ones() -> None:
    shells = set(_shell_list())
    for contract in _contracts():
        for field in ("protected_modules", "allowed_importers"):
            listed = set(contract.get(field, []))
            if listed & shells:
                assert shells <= listed, f"{contract['name']}: {field} lacks {shells - listed}"


def test_the_matcher_reads_one_segment_per_star() -> None:
    assert _matches("services.motion.service", "services.*.service")
    assert not _matches("services.motion.sub.service", "services.*.service")
    assert not _matches("services.motion.service_x", "services.*.service")
