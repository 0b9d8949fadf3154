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
    fn a_small_file_reads_whole() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.rhai");
        std::fs::write(&p, "play(hold(1));\n").unwrap();
        assert_eq!(read_text(&p, 100).unwrap(), "play(hold(1));\n");
        assert!(read_text(&p, 5).is_err());
    }
}
