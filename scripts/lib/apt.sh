# Shared body of the scripts/install-*-deps.sh scripts (POSIX sh; sourced, not run).
#
#   apt_install NAME PACKAGE...
#
# installs the Debian packages with apt-get, as root or through sudo, and says what it does
# under NAME. Another installer may hold the dpkg lock (make firmware-sim installs two sets
# in a row, CI may run apt at the same time): apt waits for it up to 5 minutes rather than
# fail. Exits non-zero, naming the packages to install by hand, when there is no apt-get or
# no way to become root.
apt_install() {
    apt_name=$1
    shift
    if [ "$#" -eq 0 ]; then
        return 0
    fi
    apt_sudo=""
    if [ "$(id -u)" -ne 0 ]; then
        if command -v sudo >/dev/null 2>&1; then
            apt_sudo=sudo
        else
            echo "$apt_name: not root and no sudo: install $* yourself" >&2
            exit 1
        fi
    fi
    if ! command -v apt-get >/dev/null 2>&1; then
        echo "$apt_name: no apt-get: install $* yourself" >&2
        exit 1
    fi
    echo "$apt_name: installing $*"
    $apt_sudo apt-get -o DPkg::Lock::Timeout=300 update -q
    $apt_sudo env DEBIAN_FRONTEND=noninteractive apt-get -o DPkg::Lock::Timeout=300 install \
        -y -q --no-install-recommends "$@"
}
