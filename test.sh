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
# Every test target is built first (benches too, so that a lint of the
# build sees them; they are not run), then tests/run_all.py runs the test
# binaries a few at a time (MPSCRIPT_TEST_JOBS), and the doctests.
# Arguments go to every test binary: `./test.sh repl` runs the tests whose
# name holds "repl".
msgs=$(mktemp)
trap 'rm -f "$msgs"' EXIT
cargo test --workspace --locked --all-targets --no-run --message-format=json-render-diagnostics >"$msgs"
python3 tests/run_all.py "$@" <"$msgs"
