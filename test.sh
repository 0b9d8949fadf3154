#!/usr/bin/env bash
# Runs the whole test suite. As root, first installs the system packages the
# tests use: iproute2 (network namespaces and veth pairs for the raw-socket
# tests), tmux (the terminal tests of `mpscript repl`) and chromium (the
# report's page and the live view opened in a headless browser). Without
# them, those tests print a SKIPPED line — and fail when CI=true.
set -euo pipefail
cd "$(dirname "$0")"
missing=()
command -v ip >/dev/null 2>&1 || missing+=(iproute2)
command -v tmux >/dev/null 2>&1 || missing+=(tmux)
[ -x /usr/bin/chromium ] || missing+=(chromium)
if [ ${#missing[@]} -gt 0 ]; then
  if [ "$(id -u)" = 0 ]; then
    (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${missing[@]}") >/dev/null 2>&1 \
      || echo "test.sh: could not install ${missing[*]}; the tests that need them will say SKIPPED (and fail under CI=true)" >&2
  else
    echo "test.sh: ${missing[*]} missing and not root: the tests that need them will say SKIPPED (and fail under CI=true)" >&2
  fi
fi
cargo test --workspace --locked
