//! Test support: a private network namespace holding a veth pair, for
//! running the fake board and the client over real raw sockets without
//! touching any other interface. Needs root (or CAP_SYS_ADMIN and
//! CAP_NET_ADMIN) and iproute2's `ip`.
//!
//! The namespace (and the veth pair inside it) is deleted when the
//! [`VethPair`] is dropped — also when a test panics.
//!
//! ```no_run
//! use solo::testnet::VethPair;
//! use solo::link::RawSocket;
//! let net = VethPair::create("doc").unwrap();
//! let board_side = RawSocket::open_in_netns(&net.board_iface, &net.netns).unwrap();
//! let pc_side = RawSocket::open_in_netns(&net.pc_iface, &net.netns).unwrap();
//! ```

use std::process::Command;

/// Why a test network could not be made: the test should skip, saying why.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TestNetError {
    #[error(
        "not running as root: a network namespace and a veth pair need root (CI runs as root)"
    )]
    NotRoot,
    #[error("iproute2's `ip` was not found: install iproute2")]
    NoIp,
    #[error("`ip {args}` failed: {stderr}")]
    Ip { args: String, stderr: String },
}

impl TestNetError {
    /// Whether this machine lacks what the test needs (root, iproute2), as
    /// opposed to a failure of the setup itself.
    pub fn is_missing_prerequisite(&self) -> bool {
        matches!(self, TestNetError::NotRoot | TestNetError::NoIp)
    }
}

/// A network namespace of its own with a veth pair `board_iface` ⇄ `pc_iface`.
#[derive(Debug)]
pub struct VethPair {
    /// Namespace name (under `/var/run/netns`).
    pub netns: String,
    /// The end the fake board uses.
    pub board_iface: String,
    /// The end the client uses.
    pub pc_iface: String,
}

/// The effective user is root (from `/proc/self/status`).
pub fn is_root() -> bool {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("Uid:"))
                .and_then(|l| l.split_whitespace().nth(2).map(|e| e == "0"))
        })
        .unwrap_or(false)
}

fn ip(args: &[&str]) -> Result<(), TestNetError> {
    let out = Command::new("ip")
        .args(args)
        .output()
        .map_err(|_| TestNetError::NoIp)?;
    if out.status.success() {
        Ok(())
    } else {
        Err(TestNetError::Ip {
            args: args.join(" "),
            stderr: String::from_utf8_lossy(&out.stderr).trim().to_string(),
        })
    }
}

impl VethPair {
    /// Make namespace `mps-TAG-PID` with the pair `mpsb0` ⇄ `mpsc0`, both up,
    /// IPv6 off (no stray traffic).
    pub fn create(tag: &str) -> Result<VethPair, TestNetError> {
        if !is_root() {
            return Err(TestNetError::NotRoot);
        }
        if Command::new("ip").arg("-V").output().is_err() {
            return Err(TestNetError::NoIp);
        }
        let netns = format!("mps-{tag}-{}", std::process::id());
        ip(&["netns", "add", &netns])?;
        let pair = VethPair {
            netns,
            board_iface: "mpsb0".into(),
            pc_iface: "mpsc0".into(),
        };
        // From here on, Drop cleans up whatever fails.
        let ns = pair.netns.as_str();
        ip(&[
            "-n",
            ns,
            "link",
            "add",
            &pair.board_iface,
            "type",
            "veth",
            "peer",
            "name",
            &pair.pc_iface,
        ])?;
        for i in [&pair.board_iface, &pair.pc_iface] {
            // Best effort: a kernel without IPv6 has no such knob.
            let _ = Command::new("ip")
                .args(["netns", "exec", ns, "sysctl", "-qw"])
                .arg(format!("net.ipv6.conf.{i}.disable_ipv6=1"))
                .output();
            ip(&["-n", ns, "link", "set", i, "arp", "off"])?;
            ip(&["-n", ns, "link", "set", i, "up"])?;
        }
        Ok(pair)
    }
}

impl Drop for VethPair {
    fn drop(&mut self) {
        // Deleting the namespace deletes the veth pair inside it.
        let _ = ip(&["netns", "del", &self.netns]);
    }
}
