#!/usr/bin/env bash
# Installs (apt) every Debian package CAGE needs to build, test and run, skipping what is there.
# Safe to run repeatedly; needs root (or sudo) only when something is missing.
# Usage: bash scripts/deps.sh [fuzz]
set -euo pipefail
PACKAGES=(
  build-essential cmake pkg-config git
  libeigen3-dev libceres-dev libpcl-dev libopencv-dev
  cyclonedds-dev cyclonedds-tools
  # DDS Security (docs/security.md): Cyclone's three plugins (libdds_security_auth/_ac/_crypto)
  # are in libddsc0debian; `cage security init` runs the openssl command; CheckSecurity links
  # libssl and libxml2.
  libddsc0debian openssl libssl-dev libxml2-dev
  libsqlite3-dev libxxhash-dev libserd-dev serdi libsord-dev
  libpqxx-dev postgresql-15
  libcli11-dev nlohmann-json3-dev libspdlog-dev
  libgtest-dev libgmock-dev
  graphviz python3 python3-rdflib
  # WordNet 3.0's database files (/usr/share/wordnet): scripts/wordnet_classes.py reads them to
  # generate kg/vocab/classes.ttl, and tests/kg/classes_test.cc regenerates and compares.
  wordnet-base
  # The Python package (python/, docs/python.md), built for and tested with /usr/bin/python3.
  # (python3-dev: Python.h, which pybind11-dev does not pull in.)
  pybind11-dev python3-pybind11 python3-dev python3-numpy python3-pytest
  librsvg2-bin
  # SPARQL over HTTP and the web inspector (docs/inspector.md): cpp-httplib; node runs the
  # reference engine (Oxigraph, from npm at build time: scripts/npm_deps.sh).
  libcpp-httplib-dev nodejs
  # The inspector's browser tests: headless Chromium driven through chromedriver (WebDriver).
  chromium chromium-driver
)
# npm: Debian's package, unless node came with its own (NodeSource's nodejs includes npm and
# conflicts with Debian's npm package).
if ! command -v npm >/dev/null 2>&1; then PACKAGES+=(npm); fi
# `deps.sh fuzz`: also the libFuzzer toolchain for scripts/fuzz.sh (clang and its runtime,
# which holds libFuzzer).
if [ "${1:-}" = fuzz ]; then
  PACKAGES+=(clang-14 libclang-rt-14-dev)
fi
missing=()
for p in "${PACKAGES[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -eq 0 ]; then
  exit 0
fi
echo "cage: installing missing Debian packages: ${missing[*]}" >&2
SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
$SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
