#!/usr/bin/env bash
# Installs exactly the Debian 12 packages the build, the tests and the tools need (idempotent).
# As root: installs what is missing. Otherwise: prints the apt-get command and exits 1.
set -euo pipefail
PACKAGES=(
  cmake make g++ gcc pkg-config
  libfastrtps-dev libfastcdr-dev fastddsgen fastdds-tools
  cyclonedds-dev cyclonedds-tools
  libeigen3-dev libyaml-cpp-dev libspdlog-dev libgtest-dev libgmock-dev
  libmuparser-dev libboost-dev libcli11-dev nlohmann-json3-dev
  python3 python3-matplotlib python3-numpy python3-yaml
  iproute2 util-linux procps
  openssl
  python3-distributed chromium libjs-dygraphs libjs-chart.js fonts-dejavu-core linux-perf
  rt-tests stress-ng clang-format
  gdb
)
# Foxglove's MCAP readers for tests/integration/test_mcap.py, the exact versions of tests/mcap/package-lock.json,
# into tests/mcap/node_modules (gitignored); again only when the lock file is newer than the installed tree.
npm_deps() {
  local dir
  dir="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)/tests/mcap"
  [ -f "$dir/package-lock.json" ] || return 0
  [ "$dir/node_modules/.package-lock.json" -nt "$dir/package-lock.json" ] && return 0
  if ! command -v npm >/dev/null; then
    # Debian 12's own Node.js 18 and npm (a machine may have Node.js from elsewhere: then it is used).
    if [ "$(id -u)" -ne 0 ]; then
      echo "npm (Node.js 18 or newer) is needed for the MCAP tests (tests/mcap). Install it with:" >&2
      echo "  sudo apt-get install -y --no-install-recommends nodejs npm" >&2
      return 1
    fi
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends nodejs npm
  fi
  (cd "$dir" && npm ci --ignore-scripts --no-audit --no-fund --loglevel=error)
}
# One dpkg-query for all of them (one per package took 0.6 s before every command).
declare -A installed=()
while read -r name status; do
  [ "$status" = "install ok installed" ] && installed[$name]=1
done < <(dpkg-query -W -f='${Package} ${Status}\n' "${PACKAGES[@]}" 2>/dev/null || true)
missing=()
for p in "${PACKAGES[@]}"; do
  [ -n "${installed[$p]:-}" ] || missing+=("$p")
done
if [ ${#missing[@]} -eq 0 ]; then npm_deps; exit 0; fi
if [ "$(id -u)" -ne 0 ]; then
  echo "Missing Debian packages. Install them with:" >&2
  echo "  sudo apt-get update && sudo apt-get install -y --no-install-recommends ${missing[*]}" >&2
  exit 1
fi
echo "Installing: ${missing[*]}" >&2
export DEBIAN_FRONTEND=noninteractive
apt-get update -qq
apt-get install -y -qq --no-install-recommends "${missing[@]}"
npm_deps
