//! Hardware-in-the-loop rehearsal over real raw sockets: `mpscript run
//! --backend solo` on one end of a veth pair, `mpscript fake-board --sim` (the
//! master board's protocol, the simulator behind its drivers) on the other,
//! in a network namespace of the test's own. Needs root and iproute2; says
//! why it skipped otherwise.

use solo::testnet::VethPair;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

const BIN: &str = env!("CARGO_BIN_EXE_mpscript");

/// Kills the fake board however the test ends.
struct Board(Child);

impl Drop for Board {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

/// The `RMSE est` line of a run summary: x, y, z in mm, then roll, pitch, yaw in degrees.
fn rmse(summary: &str) -> [f64; 6] {
    let line = summary
        .lines()
        .find(|l| l.trim_start().starts_with("RMSE est"))
        .unwrap_or_else(|| panic!("no RMSE line in\n{summary}"));
    let nums: Vec<f64> = line
        .split_whitespace()
        .filter_map(|w| w.parse::<f64>().ok())
        .collect();
    assert_eq!(nums.len(), 6, "{line}");
    std::array::from_fn(|i| nums[i])
}

#[test]
fn a_run_over_raw_ethernet_tracks_like_the_simulator() {
    let net = match VethPair::create("hil") {
        Ok(n) => n,
        Err(e) if e.is_missing_prerequisite() => {
            let _ = testkit::prerequisite(
                "a_run_over_raw_ethernet_tracks_like_the_simulator",
                Err(e.to_string()),
            );
            return;
        }
        Err(e) => panic!("{e}"),
    };
    let dir = tempfile::tempdir().unwrap();
    let script = std::path::PathBuf::from("scripts/wave.rhai");
    let offsets = dir.path().join("offsets.toml");
    let _board = Board(
        Command::new("ip")
            .args(["netns", "exec", &net.netns, BIN, "fake-board", "--iface"])
            .arg(&net.board_iface)
            .args(["--sim", "--at-home", "--indexes-known", "--write-offsets"])
            .arg(&offsets)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    );
    let t0 = Instant::now();
    while !Path::new(&offsets).exists() {
        assert!(
            t0.elapsed() < Duration::from_secs(10),
            "the fake board did not start"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    let log = dir.path().join("solo.csv");
    let out = Command::new("ip")
        .args(["netns", "exec", &net.netns, BIN, "run"])
        .arg(&script)
        .args(["--backend", "solo", "--iface"])
        .arg(&net.pc_iface)
        .arg("--offsets")
        .arg(&offsets)
        .arg("--log")
        .arg(&log)
        .output()
        .unwrap();
    let summary = text(&out.stdout);
    assert!(out.status.success(), "{summary}{}", text(&out.stderr));
    assert!(summary.contains("run summary (solo backend)"), "{summary}");
    assert!(summary.contains("stopped:    end of script"), "{summary}");
    // Packet loss and latency from the command and sensor indices.
    assert!(summary.contains("  link:       "), "{summary}");
    assert!(summary.contains("commands sent"), "{summary}");

    // The same script on the plain simulator.
    let plain = Command::new(BIN)
        .arg("run")
        .arg(&script)
        .args(["--fast", "--log"])
        .arg(dir.path().join("sim.csv"))
        .output()
        .unwrap();
    assert!(plain.status.success(), "{}", text(&plain.stderr));
    let (hil, sim) = (rmse(&summary), rmse(&text(&plain.stdout)));
    for i in 0..6 {
        // Within 2× of the simulator (and 0.05 mm/° where both are tiny).
        assert!(
            hil[i] <= (2.0 * sim[i]).max(sim[i] + 0.05),
            "axis {i}: {} over raw Ethernet vs {} on the simulator",
            hil[i],
            sim[i]
        );
    }
    // Every tick in the log, with the link's counters.
    let mut r = csv::Reader::from_path(&log).unwrap();
    let header: Vec<String> = r.headers().unwrap().iter().map(String::from).collect();
    let sent = header
        .iter()
        .position(|h| h == "link_sent")
        .expect("link columns");
    let rows: Vec<csv::StringRecord> = r.records().map(|x| x.unwrap()).collect();
    assert!(rows.len() > 16_000, "{} rows", rows.len());
    let count = |row: &csv::StringRecord| row[sent].parse::<u64>().unwrap();
    assert!(
        count(rows.last().unwrap()) > count(&rows[0]),
        "commands counted"
    );
}
