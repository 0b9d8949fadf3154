#!/usr/bin/env bash
# Runs the whole test suite. As root, first installs the system packages the
# tests use: iproute2 (network namespaces and veth pairs for the raw-socket
# test) and tmux (the terminal tests of `mpscript repl`). Without them those
# tests say why they skip.
set -euo pipefail
cd "$(dirname "$0")"
missing=()
command -v ip >/dev/null 2>&1 || missing+=(iproute2)
command -v tmux >/dev/null 2>&1 || missing+=(tmux)
if [ "$(id -u)" = 0 ] && [ ${#missing[@]} -gt 0 ]; then
  (apt-get update -qq && apt-get install -y -qq "${missing[@]}") >/dev/null 2>&1 \
    || echo "test.sh: could not install ${missing[*]}; the tests that need them will skip" >&2
fi
cargo test --workspace --locked
