#!/usr/bin/env python3
"""Run the workspace's test binaries and its doctests, a few at a time.

`cargo test` runs one test binary after another; most of this suite's
time is spent waiting (a run in real time, a terminal, a browser, a
network peer), so binaries that wait are run beside the others. Reads
the JSON messages of `cargo test --no-run --message-format=json` on
stdin; runs every test binary they name from its package's directory
(as `cargo test` does), and `cargo test --doc`, with the arguments
given here (a filter, `--nocapture`, …); prints each one's output whole
when it ends (never interleaved) under a line with its time; exits 1 if
any failed. The jobs at a time: `MPSCRIPT_TEST_JOBS`, 3 unless set.
"""

import json
import os
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor, as_completed

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
# The longest binaries first, so that the last to start is a short one (an
# order, not a requirement: a binary not named here runs after these).
LONGEST_FIRST = [
    "tests/solo_hil.rs", "tests/repl.rs", "tests/view.rs", "tests/cue_cli.rs",
    "engine/src/lib.rs", "tests/serve.rs", "tests/ros2.rs", "tests/telemetry_cli.rs",
    "backends/solo/tests/veth.rs", "tests/run_cli.rs", "backends/sim/tests/reduced.rs",
]


def binaries(messages):
    found, seen = [], set()
    for line in messages:
        line = line.strip()
        if not line.startswith("{"):
            continue
        m = json.loads(line)
        if m.get("reason") != "compiler-artifact" or not m["profile"]["test"]:
            continue
        exe = m.get("executable")
        if not exe or exe in seen:
            continue
        seen.add(exe)
        target = m["target"]
        if "bench" in target["kind"]:
            continue  # built for the lint, measured by `cargo bench`
        src = os.path.relpath(target["src_path"], ROOT)
        name = src if target["kind"][0] == "test" else f"{src} (unit tests)"
        found.append((src, name, [exe], os.path.dirname(m["manifest_path"])))
    rank = {n: i for i, n in enumerate(LONGEST_FIRST)}
    found.sort(key=lambda b: (rank.get(b[0], len(rank)), b[1]))
    return found


def run(job, args):
    _, name, command, cwd = job
    with tempfile.TemporaryFile() as out:
        t0 = time.monotonic()
        env = dict(os.environ, CARGO_MANIFEST_DIR=cwd)
        code = subprocess.call([*command, *args], cwd=cwd, stdout=out, stderr=subprocess.STDOUT, env=env)
        took = time.monotonic() - t0
        out.seek(0)
        text = out.read().decode(errors="replace")
    return name, code, took, text


def main():
    found = binaries(sys.stdin)
    if not found:
        print("run_all.py: no test binary in cargo's messages", file=sys.stderr)
        return 1
    doc = ["cargo", "test", "--workspace", "--locked", "--doc", "--"]
    found.insert(1, ("doc", "doctests", doc, ROOT))
    jobs = int(os.environ.get("MPSCRIPT_TEST_JOBS", "3"))
    failed, t0 = [], time.monotonic()
    with ThreadPoolExecutor(max_workers=max(jobs, 1)) as pool:
        runs = [pool.submit(run, b, sys.argv[1:]) for b in found]
        for done in as_completed(runs):
            name, code, took, text = done.result()
            verdict = "ok" if code == 0 else f"FAILED (exit {code})"
            print(f"\n──── {name}: {verdict} in {took:.1f} s", flush=True)
            sys.stdout.write(text)
            sys.stdout.flush()
            if code != 0:
                failed.append(name)
    print(f"\n{len(found) - 1} test binaries and the doctests in {time.monotonic() - t0:.0f} s, {jobs} at a time: "
          + (f"{len(failed)} FAILED: {', '.join(failed)}" if failed else "all passed"), flush=True)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
