"""``lfr run NAME``: names resolve through the service registry, nothing else."""

from __future__ import annotations

import importlib

import pytest

from services.registry import SERVICES, ServiceSpec
from tools.run import resolve, run_named


@pytest.mark.parametrize("spec", SERVICES, ids=lambda s: s.name)
def test_every_registry_service_resolves_to_its_main(spec: ServiceSpec) -> None:
    module = importlib.import_module(resolve(spec.name))
    assert callable(module.main)


def test_an_unknown_name_is_a_lookup_error() -> None:
    with pytest.raises(LookupError):
        resolve("scenario")  # a core module, not a service


@pytest.mark.parametrize("argv", [[], ["--config", "x.yaml"]])
def test_no_name_prints_the_usage(argv: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    assert run_named(argv) == 2
    assert "usage: lfr run NAME" in capsys.readouterr().err


def test_an_unknown_service_exits_2(capsys: pytest.CaptureFixture[str]) -> None:
    assert run_named(["nothing"]) == 2
    assert "no service named 'nothing'" in capsys.readouterr().err


def test_the_service_parser_gets_the_rest(capsys: pytest.CaptureFixture[str]) -> None:
    assert run_named(["motion", "--help"]) == 0
    assert "usage: lfr run motion" in capsys.readouterr().out
