//! The memory of a script's data through the binary: a long push loop runs
//! (Rhai's size limits, quadratic on arrays, are off under the heap meter),
//! and a runaway or one huge request stops with a clear error and exit 2.

use std::process::{Command, Output};

fn check(script: &str) -> Output {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("mem.rhai");
    std::fs::write(&path, script).unwrap();
    Command::new(env!("CARGO_BIN_EXE_mpscript"))
        .args(["check", path.to_str().unwrap()])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .env_remove("MPSCRIPT_PATH")
        .output()
        .expect("run mpscript")
}

fn text(out: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    )
}

#[test]
fn a_long_push_loop_builds_its_array_then_plays() {
    // More elements than the element-count limit of an unmetered engine.
    let out = check(
        "let a = [];\nfor i in 0..150000 { a.push(i); }\n\
         if a.len() != 150000 || a[149999] != 149999 { throw \"lost elements\"; }\n\
         hold(0.2);\n",
    );
    assert!(out.status.success(), "{}", text(&out));
}

fn assert_memory_error(script: &str, line: usize, what: &str) {
    let out = check(script);
    let t = text(&out);
    assert_eq!(out.status.code(), Some(2), "{t}");
    assert!(t.contains(what), "{t}");
    assert!(t.contains("MiB"), "{t}");
    assert!(t.contains(&format!("mem.rhai:{line}:")), "{t}");
}

#[test]
fn a_doubling_array_stops_at_the_memory_budget() {
    assert_memory_error(
        "let a = [1];\nloop { a += a; }\n",
        2,
        "the script's data passed",
    );
}

#[test]
fn a_doubling_string_stops_at_the_memory_budget() {
    assert_memory_error(
        "let s = \"ab\";\nloop { s += s; }\n",
        2,
        "the script's data passed",
    );
}

#[test]
fn one_huge_pad_is_refused_before_it_allocates() {
    for call in [
        "a.pad(1000000000, 0)",
        "s.pad(1000000000, 'x')",
        "s.pad(1000000000, \"xy\")",
        "b.pad(1000000000, 1)",
    ] {
        assert_memory_error(
            &format!("let a = [];\nlet s = \"\";\nlet b = blob();\n{call};\n"),
            4,
            "asks for more memory than is left",
        );
    }
    assert_memory_error(
        "let x = 1;\nlet b = blob(1000000000, 7);\n",
        2,
        "asks for more memory than is left",
    );
}
