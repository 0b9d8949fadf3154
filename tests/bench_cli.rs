//! `mpscript bench`: short runs of each benchmark print what they measured,
//! and the figures add up.

use std::process::Command;

const BIN: &str = env!("CARGO_BIN_EXE_mpscript");

fn bench(args: &[&str]) -> String {
    let out = Command::new(BIN)
        .arg("bench")
        .args(args)
        .output()
        .expect("mpscript runs");
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        out.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    text
}

/// The numbers after each `: ` on the line that starts with `prefix`.
fn counts(text: &str, prefix: &str) -> Vec<u64> {
    let line = text
        .lines()
        .find(|l| l.trim_start().starts_with(prefix))
        .unwrap_or_else(|| panic!("no `{prefix}` line in\n{text}"));
    line.split(": ")
        .skip(2)
        .map(|c| {
            c.split(|ch: char| !ch.is_ascii_digit())
                .next()
                .unwrap()
                .parse()
                .unwrap()
        })
        .collect()
}

#[test]
fn the_loop_histogram_counts_every_tick() {
    let text = bench(&["loop", "1"]);
    let hist = counts(&text, "lateness histogram");
    assert_eq!(hist.len(), 7, "{text}");
    let ticks: u64 = text
        .lines()
        .find(|l| l.contains(" ticks in "))
        .and_then(|l| l.split("; ").nth(1))
        .and_then(|l| l.split_whitespace().next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no tick count in\n{text}"));
    assert!(ticks >= 1000, "{text}");
    assert_eq!(hist.iter().sum::<u64>(), ticks, "{text}");
    assert!(text.contains("real-time:"), "{text}");
}

#[test]
fn the_stall_probe_and_the_fast_engine_report() {
    let text = bench(&["stalls", "0.3"]);
    assert!(text.contains("watched 0."), "{text}");
    let text = bench(&["fast", "2"]);
    for what in ["without log:", "with CSV log:"] {
        let line = text.lines().find(|l| l.contains(what)).expect(what);
        assert!(line.contains("ticks/s"), "{line}");
    }
}
