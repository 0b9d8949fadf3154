#!/usr/bin/env bash
# Runs the whole test suite. As root, first installs the system packages the
# tests use (iproute2: network namespaces and veth pairs for the raw-socket test).
set -euo pipefail
cd "$(dirname "$0")"
if [ "$(id -u)" = 0 ] && ! command -v ip >/dev/null 2>&1; then
  (apt-get update -qq && apt-get install -y -qq iproute2) >/dev/null 2>&1 \
    || echo "test.sh: could not install iproute2; the raw-socket test will be skipped" >&2
fi
cargo test --workspace --locked
