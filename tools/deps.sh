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
)
missing=()
for p in "${PACKAGES[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
[ ${#missing[@]} -eq 0 ] && exit 0
if [ "$(id -u)" -ne 0 ]; then
  echo "Missing Debian packages. Install them with:" >&2
  echo "  sudo apt-get update && sudo apt-get install -y --no-install-recommends ${missing[*]}" >&2
  exit 1
fi
echo "Installing: ${missing[*]}" >&2
export DEBIAN_FRONTEND=noninteractive
apt-get update -qq
apt-get install -y -qq --no-install-recommends "${missing[@]}"
