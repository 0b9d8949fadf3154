//! Reading the files a user names, with bounds: a script, a module or a
//! log that is a device (`/dev/zero`), a sparse file or a mistake must be
//! refused after reading a bounded amount, not after filling the memory.

use std::io::Read;
use std::path::Path;

/// Largest script or module source (bytes): 16 MiB, some hundred times
/// the largest recipe library.
pub const MAX_SCRIPT_BYTES: u64 = 16 << 20;

/// Longest line of a run log (bytes): a row of the widest log is ≈ 1.5 kB.
pub const MAX_LOG_LINE: usize = 64 << 10;

/// Memory a report takes per byte of its log: the text itself, and its
/// columns of numbers (a field of about nine characters becomes one 8-byte
/// value), the second half's columns copied once when the two halves join.
pub const LOG_MEMORY_PER_BYTE: f64 = 2.5;

/// Memory the system can hand out without swapping (`MemAvailable` of
/// `/proc/meminfo`), bytes; `None` where that cannot be read.
pub fn available_memory() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024)
}

/// A log too large for the memory there is, and what reading it would take.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error(
    "the log is {:.1} GB: reading it takes about {:.1} GB of memory and {:.1} GB is \
     available; report a part of it (its header line and a range of rows, e.g. \
     `(head -n 1 LOG; sed -n '2000000,2600000p' LOG) > part.csv`) or free some memory",
    *len as f64 / 1e9,
    need / 1e9,
    *available as f64 / 1e9
)]
pub struct LogTooLarge {
    /// The log's size (bytes).
    pub len: u64,
    /// Memory reading it takes (bytes).
    pub need: f64,
    /// Memory available (bytes).
    pub available: u64,
}

/// Whether a log of `len` bytes can be read with `available` bytes of
/// memory; if not, what it would take.
pub fn log_fits(len: u64, available: Option<u64>) -> Result<(), LogTooLarge> {
    let Some(available) = available else {
        return Ok(());
    };
    let need = len as f64 * LOG_MEMORY_PER_BYTE;
    if need <= available as f64 {
        return Ok(());
    }
    Err(LogTooLarge {
        len,
        need,
        available,
    })
}

/// Read a text file of at most `max` bytes; a longer one (or an endless
/// device) is refused having read `max + 1` bytes.
pub fn read_text(path: &Path, max: u64) -> std::io::Result<String> {
    let mut text = String::new();
    let file = std::fs::File::open(path)?;
    file.take(max + 1).read_to_string(&mut text)?;
    if text.len() as u64 > max {
        return Err(std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            format!(
                "it is larger than {} MiB: not a script (is it the right file?)",
                max >> 20
            ),
        ));
    }
    Ok(text)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_endless_device_is_refused_after_a_bounded_read() {
        let e = read_text(Path::new("/dev/zero"), 1 << 20).unwrap_err();
        assert!(e.to_string().contains("larger than 1 MiB"), "{e}");
    }

    #[test]
    fn a_log_larger_than_the_memory_is_refused_with_what_it_takes() {
        assert!(log_fits(1 << 30, Some(4 << 30)).is_ok());
        assert!(log_fits(1 << 40, None).is_ok());
        let e = log_fits(4_000_000_000, Some(8_000_000_000))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("4.0 GB") && e.contains("10.0 GB") && e.contains("8.0 GB is available"),
            "{e}"
        );
        // This machine answers, and has some memory.
        assert!(available_memory().is_some_and(|b| b > 1 << 20));
    }

    #[test]
    fn a_small_file_reads_whole() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.rhai");
        std::fs::write(&p, "play(hold(1));\n").unwrap();
        assert_eq!(read_text(&p, 100).unwrap(), "play(hold(1));\n");
        assert!(read_text(&p, 5).is_err());
    }
}
