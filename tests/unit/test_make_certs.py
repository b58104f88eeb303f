"""scripts/make-certs.sh run for real into a temporary directory: modes, owners and key usages.

Every private key is 0600 in a 0700 directory whatever the options; ``--for-containers`` only
hands the identity's files to the container user. Service certificates may authenticate a
client only; the router's may serve (and dial its own listener for the healthcheck). The
usages are read with ``openssl x509 -ext`` and exercised with ``openssl verify -purpose``,
which applies the extendedKeyUsage the way a TLS peer does.
"""

from __future__ import annotations

import os
import shutil
import stat
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
MAKE_CERTS = REPO / "scripts" / "make-certs.sh"
SERVICES = ("gateway", "motion", "monitor", "sim_follower")
CLIENT_AUTH = "TLS Web Client Authentication"
SERVER_AUTH = "TLS Web Server Authentication"

pytestmark = pytest.mark.skipif(shutil.which("openssl") is None, reason="openssl not installed")
as_root = pytest.mark.skipif(os.geteuid() != 0, reason="--for-containers chowns: needs root")


def make_certs(out: Path, *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [str(MAKE_CERTS), "--out", str(out), *args],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )


def mode(path: Path) -> int:
    return stat.S_IMODE(path.stat().st_mode)


def usages(cert: Path) -> set[str]:
    shown = subprocess.run(
        ["openssl", "x509", "-noout", "-ext", "extendedKeyUsage", "-in", str(cert)],
        capture_output=True,
        text=True,
        timeout=30,
        check=True,
    ).stdout
    # "X509v3 Extended Key Usage: \n    TLS Web Server Authentication, TLS Web Client ..."
    return {u.strip() for u in shown.splitlines()[1].split(",")}


def verifies_for(out: Path, identity: str, purpose: str) -> bool:
    done = subprocess.run(
        [
            "openssl",
            "verify",
            "-CAfile",
            str(out / "ca" / "ca.crt"),
            "-purpose",
            purpose,
            str(out / identity / "cert.pem"),
        ],
        capture_output=True,
        text=True,
        timeout=30,
        check=False,
    )
    return done.returncode == 0


def assert_private(out: Path, identities: tuple[str, ...]) -> None:
    assert mode(out) == 0o700
    assert mode(out / "ca") == 0o700
    assert mode(out / "ca" / "ca.key") == 0o600
    for identity in identities:
        assert mode(out / identity) == 0o700, identity
        assert mode(out / identity / "key.pem") == 0o600, identity
        assert mode(out / identity / "cert.pem") == 0o644, identity


@pytest.fixture(scope="module")
def certs(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("pki") / "certs"
    done = make_certs(out, "router", *SERVICES)
    assert done.returncode == 0, done.stderr
    return out


def test_keys_are_0600_in_0700_directories(certs: Path) -> None:
    assert_private(certs, ("router", *SERVICES))
    assert (certs / ".gitignore").read_text() == "*\n"


@pytest.mark.parametrize("identity", SERVICES)
def test_service_certificates_authenticate_clients_only(certs: Path, identity: str) -> None:
    assert usages(certs / identity / "cert.pem") == {CLIENT_AUTH}
    assert verifies_for(certs, identity, "sslclient")
    # A stolen service key cannot pose as a TLS server (the router, or anything else).
    assert not verifies_for(certs, identity, "sslserver")


def test_router_certificate_serves_and_dials_its_own_listener(certs: Path) -> None:
    assert usages(certs / "router" / "cert.pem") == {SERVER_AUTH, CLIENT_AUTH}
    assert verifies_for(certs, "router", "sslserver")
    assert verifies_for(certs, "router", "sslclient")


def test_a_reissued_key_does_not_inherit_a_loose_mode(tmp_path: Path) -> None:
    out = tmp_path / "certs"
    assert make_certs(out, "gateway").returncode == 0
    key = out / "gateway" / "key.pem"
    old = key.read_bytes()
    key.chmod(0o644)
    (out / "gateway").chmod(0o755)
    done = make_certs(out, "gateway")
    assert done.returncode == 0, done.stderr
    assert key.read_bytes() != old
    assert_private(out, ("gateway",))
    assert not (out / "gateway" / "key.pem.new").exists()


@as_root
def test_for_containers_changes_the_owner_never_the_mode(tmp_path: Path) -> None:
    out = tmp_path / "certs"
    done = make_certs(out, "--for-containers", "router", "gateway")
    assert done.returncode == 0, done.stderr
    assert make_certs(out, "monitor").returncode == 0  # a host-side client, same CA
    assert_private(out, ("router", "gateway", "monitor"))
    for identity in ("router", "gateway"):
        for path in (out / identity, out / identity / "key.pem", out / identity / "cert.pem"):
            assert (path.stat().st_uid, path.stat().st_gid) == (10001, 10001), path
    monitor_key = (out / "monitor" / "key.pem").stat()
    assert (monitor_key.st_uid, monitor_key.st_gid) == (os.getuid(), os.getgid())
    assert (out / "ca" / "ca.key").stat().st_uid == os.getuid()


@as_root
def test_owner_option_names_another_container_user(tmp_path: Path) -> None:
    out = tmp_path / "certs"
    done = make_certs(out, "--for-containers", "--owner", "12345:23456", "vision")
    assert done.returncode == 0, done.stderr
    key = (out / "vision" / "key.pem").stat()
    assert (key.st_uid, key.st_gid, stat.S_IMODE(key.st_mode)) == (12345, 23456, 0o600)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("--owner", "lfr", "--for-containers"), "--owner must be UID:GID"),
        (("--days", "soon"), "--days must be a whole number"),
        (("Gateway",), "identity must match"),
        (("ca",), "'ca' is reserved"),
    ],
)
def test_bad_options_fail_before_writing(
    tmp_path: Path, args: tuple[str, ...], message: str
) -> None:
    out = tmp_path / "certs"
    done = make_certs(out, *args)
    assert done.returncode == 2
    assert message in done.stderr
    assert not out.exists()


@pytest.mark.skipif(shutil.which("setpriv") is None, reason="setpriv not installed")
@as_root
def test_for_containers_without_root_fails_before_writing(tmp_path: Path) -> None:
    """The check itself: as root, drop to nobody (setpriv) to be the unprivileged operator."""
    out = tmp_path / "certs"
    done = subprocess.run(
        [
            "setpriv",
            "--reuid=65534",
            "--regid=65534",
            "--clear-groups",
            str(MAKE_CERTS),
            "--out",
            str(out),
            "--for-containers",
            "gateway",
        ],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert done.returncode == 2, done.stderr
    assert "run it as root" in done.stderr
    assert not out.exists()
