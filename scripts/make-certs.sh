#!/usr/bin/env bash
# Make the TLS material for the hardware profile's Zenoh bus: one private CA, and for each
# identity a key and a certificate signed by it whose subject CN is the service name. The
# router's ACL (config/zenoh/secure/router.json5) grants rights by that CN, so a certificate
# *is* the permission set of the service it names. See docs/security.md.
#
# Usage: scripts/make-certs.sh [--out DIR] [--days N] [--router-san SAN[,SAN...]]
#                              [--for-containers [--owner UID:GID]] [--force] [IDENTITY...]
#
#   --out DIR          where to write (default ./certs); created mode 0700 and given its own
#                      .gitignore ("*") so nothing in it can be committed by accident.
#   --days N           validity of every certificate (default 365).
#   --router-san LIST  extra subjectAltNames of the router certificate, e.g.
#                      "DNS:robot.local,IP:192.168.1.10": the name or address the leader PC
#                      dials. Always included: DNS:router (its compose service name),
#                      DNS:localhost, IP:127.0.0.1. Clients verify it (verify_name_on_connect).
#   --for-containers   give each named identity's directory and files to the container user
#                      (10001:10001, the Dockerfile's `lfr`), so the service reads its key
#                      through the bind mount and no other user of the host can. The mode
#                      stays 0600: only the owner changes. Needs root (chown). Without it the
#                      files belong to whoever ran the script, as a client on the host (e.g.
#                      a monitor) needs.
#   --owner UID:GID    the owner --for-containers gives (default 10001:10001).
#   --force            replace an existing CA (default: reuse DIR/ca, add missing identities).
#   IDENTITY...        default: every identity of the project (list below).
#
# Layout: DIR/ca/ca.key (the CA's key: keep it off the robots), DIR/ca/ca.crt, and per identity
# DIR/<identity>/{ca.crt,cert.pem,key.pem}; compose.secure.yaml mounts DIR/<service> at
# /run/lfr/tls in that service's container only, so a service never sees another's key.
#
# Keys: ECDSA P-256 in PKCS#8 (what rustls, Zenoh's TLS stack, loads), always mode 0600 in a
# 0700 directory. Certificates X.509 v3 with subjectAltName (webpki checks names only in SANs,
# never in the CN) and extendedKeyUsage, which webpki checks on both ends of mutual TLS:
# clientAuth only for every service (each only dials the router); serverAuth for the router's
# listener, plus clientAuth because its compose healthcheck dials that listener with the same
# certificate (a complete mutual handshake: a check without a client certificate would leave
# a failed handshake in the router's log every 2 s). The CN `router` has no ACL policy, so as a
# client it is denied everything.
set -euo pipefail

DEFAULT_IDENTITIES=(router intention motion gateway leader_sensor vision recorder operator
                    monitor sim_follower sim_leptrino viz)
OUT=certs
DAYS=365
ROUTER_SAN=""
FOR_CONTAINERS=0
OWNER=10001:10001
FORCE=0
IDENTITIES=()

die() { echo "make-certs.sh: $*" >&2; exit 2; }

while [[ $# -gt 0 ]]; do
  case "$1" in
    --out) OUT="${2:?--out needs a directory}"; shift 2 ;;
    --days) DAYS="${2:?--days needs a number}"; shift 2 ;;
    --router-san) ROUTER_SAN="${2:?--router-san needs a list}"; shift 2 ;;
    --for-containers) FOR_CONTAINERS=1; shift ;;
    --owner) OWNER="${2:?--owner needs UID:GID}"; shift 2 ;;
    --force) FORCE=1; shift ;;
    -h|--help) awk 'NR > 1 && /^set -e/ { exit } NR > 1' "$0"; exit 0 ;;
    -*) die "unknown option $1" ;;
    *) IDENTITIES+=("$1"); shift ;;
  esac
done
[[ ${#IDENTITIES[@]} -gt 0 ]] || IDENTITIES=("${DEFAULT_IDENTITIES[@]}")
[[ "$DAYS" =~ ^[0-9]+$ ]] || die "--days must be a whole number: $DAYS"
[[ "$OWNER" =~ ^[0-9]+:[0-9]+$ ]] || die "--owner must be UID:GID in numbers: $OWNER"
command -v openssl >/dev/null || die "openssl is not installed"
# Checked before anything is written: a 0600 key left to the wrong owner is unreadable.
[[ $FOR_CONTAINERS -eq 0 || $(id -u) -eq 0 ]] \
  || die "--for-containers gives the keys to $OWNER (chown): run it as root, e.g. with sudo"
for id in "${IDENTITIES[@]}"; do
  # A CN becomes an ACL subject and a directory name: keep it to one lowercase key chunk.
  [[ "$id" =~ ^[a-z0-9_]+$ ]] || die "identity must match [a-z0-9_]+: $id"
  [[ "$id" != ca ]] || die "'ca' is reserved for the CA directory"
done

umask 077
mkdir -p "$OUT"
chmod 700 "$OUT"
printf '*\n' >"$OUT/.gitignore"

new_key() {  # new_key FILE [OWNER]: ECDSA P-256, PKCS#8 PEM, mode 0600
  # Written to a new file and renamed over FILE, so a reissued key never inherits the mode or
  # owner of the file it replaces, not even for a moment.
  rm -f "$1.new"
  openssl genpkey -algorithm EC -pkeyopt ec_paramgen_curve:P-256 -out "$1.new" 2>/dev/null
  chmod 600 "$1.new"
  [[ -z "${2:-}" ]] || chown "$2" "$1.new"
  mv -f "$1.new" "$1"
}

make_ca() {
  mkdir -p "$OUT/ca"
  chmod 700 "$OUT/ca"
  new_key "$OUT/ca/ca.key"
  openssl req -x509 -new -key "$OUT/ca/ca.key" -sha256 -days "$DAYS" \
    -subj "/O=lfr/CN=lfr-ca" \
    -addext "basicConstraints=critical,CA:TRUE,pathlen:0" \
    -addext "keyUsage=critical,keyCertSign,cRLSign" \
    -addext "subjectKeyIdentifier=hash" \
    -out "$OUT/ca/ca.crt"
}

san_for() {  # san_for IDENTITY: the subjectAltName list of its certificate
  local san="DNS:$1"
  if [[ "$1" == router ]]; then
    san="$san,DNS:localhost,IP:127.0.0.1"
    [[ -z "$ROUTER_SAN" ]] || san="$san,$ROUTER_SAN"
  fi
  printf '%s' "$san"
}

eku_for() {  # eku_for IDENTITY: the extendedKeyUsage of its certificate (see the top)
  if [[ "$1" == router ]]; then printf 'serverAuth,clientAuth'; else printf 'clientAuth'; fi
}

make_leaf() {  # make_leaf IDENTITY
  local id="$1" dir="$OUT/$1" ext owner=""
  [[ $FOR_CONTAINERS -eq 0 ]] || owner="$OWNER"
  mkdir -p "$dir"
  chmod 700 "$dir"
  new_key "$dir/key.pem" "$owner"
  ext="$(mktemp)"
  cat >"$ext" <<EOF
basicConstraints=critical,CA:FALSE
keyUsage=critical,digitalSignature
extendedKeyUsage=$(eku_for "$id")
subjectAltName=$(san_for "$id")
subjectKeyIdentifier=hash
authorityKeyIdentifier=keyid
EOF
  openssl req -new -key "$dir/key.pem" -subj "/O=lfr/CN=$id" -out "$dir/cert.csr"
  openssl x509 -req -in "$dir/cert.csr" -CA "$OUT/ca/ca.crt" -CAkey "$OUT/ca/ca.key" \
    -CAcreateserial -days "$DAYS" -sha256 -extfile "$ext" -out "$dir/cert.pem" 2>/dev/null
  rm -f "$dir/cert.csr" "$ext"
  cp "$OUT/ca/ca.crt" "$dir/ca.crt"
  chmod 644 "$dir/cert.pem" "$dir/ca.crt"
  [[ -z "$owner" ]] || chown "$owner" "$dir" "$dir/cert.pem" "$dir/ca.crt"
  openssl verify -CAfile "$OUT/ca/ca.crt" "$dir/cert.pem" >/dev/null \
    || die "certificate of $id does not verify against the CA"
}

if [[ $FORCE -eq 1 || ! -s "$OUT/ca/ca.crt" || ! -s "$OUT/ca/ca.key" ]]; then
  make_ca
  echo "CA: $OUT/ca/ca.crt (key $OUT/ca/ca.key: keep it off the robots)"
fi
for id in "${IDENTITIES[@]}"; do
  make_leaf "$id"
  echo "$id: $OUT/$id/{cert.pem,key.pem,ca.crt} CN=$id SAN=$(san_for "$id")" \
    "EKU=$(eku_for "$id")$([[ $FOR_CONTAINERS -eq 0 ]] || printf ' owner %s' "$OWNER")"
done
