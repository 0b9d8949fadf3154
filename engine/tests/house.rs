//! The engine's layout, checked from its source: no import cycle between
//! its modules (at every level of the module tree), and no function on the
//! real-time path (a doc comment with a `# Real-time` section) longer than
//! [`HOT_FN_MAX_LINES`], no engine function returns its error as a bare
//! `String`, and the engine serves nothing over TCP (its servers are the
//! crates above it).
//!
//! The scan reads `engine/src`: a reference is `crate::a::b`, a `use
//! crate::{a, b}` group or `super::x`; comments, `#[cfg(test)]` items and
//! `tests.rs` files are left out (tests may reach anywhere).

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// The longest a real-time function may be (lines from `fn` to its brace).
const HOT_FN_MAX_LINES: usize = 80;

/// One source file: its module path (`["script", "producer"]`) and its text
/// without comments and test-only items.
struct Source {
    module: Vec<String>,
    file: PathBuf,
    code: String,
    raw: String,
}

/// A crate of the workspace: its folder (relative to the root) and whether
/// it is a library of the product (the binary may carry its errors as text
/// to print, and the tests' support under `tests/` its skip reasons).
struct Crate {
    dir: String,
    library: bool,
}

/// The root of the workspace.
fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .to_path_buf()
}

/// The members of the workspace, from the root `Cargo.toml`.
fn crates() -> Vec<Crate> {
    let root = workspace_root();
    let manifest = std::fs::read_to_string(root.join("Cargo.toml")).unwrap();
    let list = manifest
        .split_once("members = [")
        .and_then(|(_, rest)| rest.split_once(']'))
        .map(|(list, _)| list)
        .expect("the root Cargo.toml lists the workspace's members");
    list.split(',')
        .map(|m| m.trim().trim_matches('"').to_string())
        .filter(|m| !m.is_empty())
        .map(|dir| Crate {
            library: root.join(&dir).join("src/lib.rs").exists() && !dir.starts_with("tests/"),
            dir,
        })
        .collect()
}

/// The sources of the crate in `dir` (relative to the workspace's root).
fn sources_of(dir: &str) -> Vec<Source> {
    let root = workspace_root().join(dir).join("src");
    let mut out = Vec::new();
    let mut stack = vec![root.clone()];
    while let Some(folder) = stack.pop() {
        for entry in std::fs::read_dir(&folder).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                stack.push(path);
                continue;
            }
            if path.extension().and_then(|e| e.to_str()) != Some("rs") {
                continue;
            }
            let rel = path.strip_prefix(&root).unwrap();
            let mut module: Vec<String> = rel
                .iter()
                .map(|c| c.to_str().unwrap().trim_end_matches(".rs").to_string())
                .collect();
            match module.last().map(String::as_str) {
                Some("tests") => continue,
                Some("mod") => {
                    module.pop();
                }
                Some("lib") | Some("main") if module.len() == 1 => {
                    module.pop();
                }
                _ => {}
            }
            let raw = std::fs::read_to_string(&path).unwrap();
            let code = strip_tests(&strip_comments(&raw));
            out.push(Source {
                module,
                file: Path::new(dir).join("src").join(rel),
                code,
                raw,
            });
        }
    }
    out.sort_by(|a, b| a.module.cmp(&b.module));
    out
}

/// The sources of every crate of the workspace, crate by crate.
fn workspace_sources() -> Vec<(Crate, Vec<Source>)> {
    let all: Vec<(Crate, Vec<Source>)> = crates()
        .into_iter()
        .map(|c| {
            let s = sources_of(&c.dir);
            (c, s)
        })
        .collect();
    let engine = all.iter().find(|(c, _)| c.dir == "engine");
    assert!(
        all.len() >= 5 && engine.is_some_and(|(_, s)| s.len() > 30),
        "the scan found the workspace's crates and the engine's sources"
    );
    all
}

/// Blank out `//` comments (line and doc) and string literals' contents, so
/// that a path in a doc link or a message is not a reference.
fn strip_comments(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for line in text.lines() {
        let mut kept = String::new();
        let mut chars = line.chars().peekable();
        let mut in_str = false;
        while let Some(c) = chars.next() {
            if in_str {
                if c == '\\' {
                    chars.next();
                } else if c == '"' {
                    in_str = false;
                    kept.push('"');
                }
                continue;
            }
            if c == '/' && chars.peek() == Some(&'/') {
                break;
            }
            if c == '"' {
                in_str = true;
            }
            kept.push(c);
        }
        out.push_str(&kept);
        out.push('\n');
    }
    out
}

/// Remove every item marked `#[cfg(test)]` (up to its closing brace or `;`).
fn strip_tests(code: &str) -> String {
    let mut out = String::new();
    let mut rest = code;
    while let Some(i) = rest.find("#[cfg(test)]") {
        out.push_str(&rest[..i]);
        let after = &rest[i..];
        let end = item_end(after);
        // Keep the line count: the hot-path scan reports lines.
        out.extend(after[..end].chars().filter(|c| *c == '\n'));
        rest = &after[end..];
    }
    out.push_str(rest);
    out
}

/// Byte length of the item starting at `s`: through its matching `}` or its `;`.
fn item_end(s: &str) -> usize {
    let (mut braces, mut other) = (0usize, 0usize);
    for (i, c) in s.char_indices() {
        match c {
            '{' => braces += 1,
            '}' => {
                braces = braces.saturating_sub(1);
                if braces == 0 {
                    return i + 1;
                }
            }
            '(' | '[' => other += 1,
            ')' | ']' => other = other.saturating_sub(1),
            ';' if braces == 0 && other == 0 => return i + 1,
            _ => {}
        }
    }
    s.len()
}

/// The module paths `code` refers to, absolute (`["kinematics", "inverse"]`).
fn references(module: &[String], code: &str) -> BTreeSet<Vec<String>> {
    let mut refs = BTreeSet::new();
    let ident = |s: &str| -> String {
        s.chars()
            .take_while(|c| c.is_alphanumeric() || *c == '_')
            .collect()
    };
    let path_from = |s: &str| -> Vec<String> {
        let mut p = Vec::new();
        let mut rest = s;
        loop {
            let id = ident(rest);
            if id.is_empty() {
                break;
            }
            rest = &rest[id.len()..];
            p.push(id);
            if let Some(r) = rest.strip_prefix("::") {
                rest = r;
            } else {
                break;
            }
        }
        p
    };
    for (i, _) in code.match_indices("crate::") {
        let before = code[..i].chars().last();
        if before.is_some_and(|c| c.is_alphanumeric() || c == '_') {
            continue;
        }
        let rest = &code[i + "crate::".len()..];
        if let Some(group) = rest.strip_prefix('{') {
            let end = item_end(&format!("{{{group}")) - 1;
            for part in group[..end.min(group.len())].split(',') {
                let p = path_from(part.trim());
                if !p.is_empty() {
                    refs.insert(p);
                }
            }
        } else {
            let p = path_from(rest);
            if !p.is_empty() {
                refs.insert(p);
            }
        }
    }
    // `super::x` in module `a::b` (file `a/b.rs` or `a/b/mod.rs`) names `a::x`.
    let base = module[..module.len().saturating_sub(1)].to_vec();
    for (i, _) in code.match_indices("super::") {
        let before = code[..i].chars().last();
        if before.is_some_and(|c| c.is_alphanumeric() || c == '_' || c == ':') {
            continue;
        }
        let rest = &code[i + "super::".len()..];
        let mut p = base.clone();
        if let Some(group) = rest.strip_prefix('{') {
            for part in group.split('}').next().unwrap_or("").split(',') {
                let q = path_from(part.trim());
                if !q.is_empty() {
                    let mut r = p.clone();
                    r.extend(q);
                    refs.insert(r);
                }
            }
        } else {
            p.extend(path_from(rest));
            refs.insert(p);
        }
    }
    refs
}

/// Strongly connected components with more than one member (Tarjan).
fn cycles(graph: &BTreeMap<String, BTreeSet<String>>) -> Vec<Vec<String>> {
    struct T<'a> {
        g: &'a BTreeMap<String, BTreeSet<String>>,
        index: BTreeMap<&'a str, usize>,
        low: BTreeMap<&'a str, usize>,
        stack: Vec<&'a str>,
        on: BTreeSet<&'a str>,
        next: usize,
        out: Vec<Vec<String>>,
    }
    fn visit<'a>(t: &mut T<'a>, v: &'a str) {
        t.index.insert(v, t.next);
        t.low.insert(v, t.next);
        t.next += 1;
        t.stack.push(v);
        t.on.insert(v);
        if let Some(ws) = t.g.get(v) {
            for w in ws {
                let w = w.as_str();
                if !t.index.contains_key(w) {
                    visit(t, w);
                    let lw = t.low[w];
                    let lv = t.low[v];
                    t.low.insert(v, lv.min(lw));
                } else if t.on.contains(w) {
                    let iw = t.index[w];
                    let lv = t.low[v];
                    t.low.insert(v, lv.min(iw));
                }
            }
        }
        if t.low[v] == t.index[v] {
            let mut comp = Vec::new();
            while let Some(w) = t.stack.pop() {
                t.on.remove(w);
                comp.push(w.to_string());
                if w == v {
                    break;
                }
            }
            if comp.len() > 1 {
                comp.sort();
                t.out.push(comp);
            }
        }
    }
    let mut t = T {
        g: graph,
        index: BTreeMap::new(),
        low: BTreeMap::new(),
        stack: Vec::new(),
        on: BTreeSet::new(),
        next: 0,
        out: Vec::new(),
    };
    for v in graph.keys() {
        if !t.index.contains_key(v.as_str()) {
            visit(&mut t, v);
        }
    }
    t.out
}

/// The graph of the children of module `parent` (`[]` is the crate): an edge
/// `a → b` when code in `parent::a` (or below it) refers to `parent::b`.
fn graph_under(parent: &[String], srcs: &[Source]) -> BTreeMap<String, BTreeSet<String>> {
    let mut g: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for s in srcs {
        if s.module.len() <= parent.len() || s.module[..parent.len()] != *parent {
            continue;
        }
        let from = s.module[parent.len()].clone();
        g.entry(from.clone()).or_default();
        for r in references(&s.module, &s.code) {
            if r.len() > parent.len() && r[..parent.len()] == *parent {
                let to = &r[parent.len()];
                if *to != from
                    && srcs.iter().any(|t| {
                        t.module.get(parent.len()) == Some(to)
                            && t.module[..parent.len()] == *parent
                    })
                {
                    g.entry(from.clone()).or_default().insert(to.clone());
                }
            }
        }
    }
    g
}

#[test]
fn no_module_of_any_crate_is_in_an_import_cycle() {
    let mut found = Vec::new();
    for (krate, srcs) in workspace_sources() {
        found.extend(cycles_in(&krate.dir, &srcs));
    }
    assert!(found.is_empty(), "import cycles:\n{}", found.join("\n"));
}

/// The import cycles among the modules of one crate, each as a line.
fn cycles_in(krate: &str, srcs: &[Source]) -> Vec<String> {
    let parents: BTreeSet<Vec<String>> = srcs
        .iter()
        .flat_map(|s| (0..s.module.len()).map(|n| s.module[..n].to_vec()))
        .collect();
    let mut found = Vec::new();
    for p in &parents {
        let g = graph_under(p, srcs);
        for c in cycles(&g) {
            let edges: Vec<String> = c
                .iter()
                .flat_map(|a| {
                    g[a].iter()
                        .filter(|b| c.contains(b))
                        .map(move |b| format!("{a} → {b}"))
                })
                .collect();
            found.push(format!(
                "{krate}: under `crate{}`: {} ({})",
                p.iter().map(|m| format!("::{m}")).collect::<String>(),
                c.join(", "),
                edges.join(", ")
            ));
        }
    }
    found
}

#[test]
fn the_scan_sees_a_cycle_when_there_is_one() {
    let src = |module: &[&str], file: &str, code: &str| Source {
        module: module.iter().map(|s| s.to_string()).collect(),
        file: PathBuf::from(file),
        code: strip_tests(&strip_comments(code)),
        raw: code.to_string(),
    };
    let srcs = vec![
        src(&["a"], "a.rs", "use crate::b::X;\n"),
        src(&["b"], "b/mod.rs", "mod c;\n"),
        src(&["b", "c"], "b/c.rs", "use crate::{pose, a::Y};\n"),
        src(
            &["d"],
            "d.rs",
            "/// [`crate::a`]\n#[cfg(test)]\nmod t { use crate::a; }\n",
        ),
        src(&["pose"], "pose.rs", "fn f() { let s = \"crate::d\"; }\n"),
    ];
    let g = graph_under(&[], &srcs);
    assert_eq!(cycles(&g), vec![vec!["a".to_string(), "b".to_string()]]);
    // A circle between two modules of another crate, as the fake board's
    // and the transport's once were, is found there too.
    let solo = vec![
        src(
            &["fake_board"],
            "fake_board.rs",
            "use crate::transport::Clock;\n",
        ),
        src(
            &["transport"],
            "transport.rs",
            "use crate::fake_board::FakeBoard;\n",
        ),
        src(
            &["fake_board", "lockstep"],
            "fake_board/lockstep.rs",
            "use super::FakeBoard;\n",
        ),
    ];
    let found = cycles_in("backends/solo", &solo);
    assert_eq!(found.len(), 1, "{found:?}");
    assert!(found[0].starts_with("backends/solo: under `crate`: fake_board, transport"));
    assert!(g["d"].is_empty(), "doc links and test items are no edges");
    assert!(g["pose"].is_empty(), "strings are no edges");
}

#[test]
fn real_time_functions_are_short() {
    let mut long = Vec::new();
    let mut seen = 0;
    for s in workspace_sources().into_iter().flat_map(|(_, s)| s) {
        let lines: Vec<&str> = s.raw.lines().collect();
        let code: Vec<&str> = s.code.lines().collect();
        let mut doc_real_time = false;
        for (i, line) in lines.iter().enumerate() {
            let t = line.trim_start();
            if t.starts_with("///") {
                if t.contains("# Real-time") {
                    doc_real_time = true;
                }
                continue;
            }
            if t.starts_with("#[") {
                continue;
            }
            let is_fn = code.get(i).is_some_and(|c| {
                let c = c.trim_start();
                ["fn ", "pub fn ", "pub(crate) fn ", "pub(super) fn "]
                    .iter()
                    .any(|p| c.starts_with(p))
            });
            if doc_real_time && is_fn {
                seen += 1;
                let rest: String = code[i..].join("\n");
                let len = rest[..item_end(&rest)].lines().count();
                if len > HOT_FN_MAX_LINES {
                    long.push(format!("{}:{}: {len} lines", s.file.display(), i + 1));
                }
            }
            doc_real_time = false;
        }
    }
    assert!(seen > 20, "the scan found the real-time functions ({seen})");
    assert!(
        long.is_empty(),
        "real-time functions over {HOT_FN_MAX_LINES} lines (split them into named steps):\n{}",
        long.join("\n")
    );
}

/// Lines of `code` whose result type carries its error as a bare `String`.
fn string_errors(code: &str) -> Vec<usize> {
    code.lines()
        .enumerate()
        .filter(|(_, l)| {
            let l: String = l.chars().filter(|c| !c.is_whitespace()).collect();
            l.find("Result<")
                .is_some_and(|i| l[i..].contains(",String>"))
        })
        .map(|(i, _)| i + 1)
        .collect()
}

#[test]
fn the_libraries_return_typed_errors() {
    // The scan sees one when there is one.
    assert_eq!(
        string_errors("fn ok() -> Result<(), Error> {}\nfn f() -> Result<u8, String> {}\n"),
        vec![2]
    );
    let found: Vec<String> = workspace_sources()
        .iter()
        .filter(|(c, _)| c.library)
        .flat_map(|(_, s)| s)
        .flat_map(|s| {
            string_errors(&s.code)
                .into_iter()
                .map(move |n| format!("{}:{n}", s.file.display()))
        })
        .collect();
    assert!(
        found.is_empty(),
        "`Result<_, String>` in a library (give the module a typed error, thiserror):\n{}",
        found.join("\n")
    );
}

/// The crates the engine links, as `cargo tree` lists them (one name a line),
/// with its default features or without (the real-time core); `None` when
/// `cargo` cannot be run here.
fn engine_tree(default_features: bool) -> Option<BTreeSet<String>> {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let mut cmd = std::process::Command::new(cargo);
    cmd.current_dir(env!("CARGO_MANIFEST_DIR")).args([
        "tree",
        "--offline",
        "-p",
        "mpscript-engine",
        "-e",
        "normal",
        "--prefix",
        "none",
        "--format",
        "{p}",
    ]);
    if !default_features {
        cmd.arg("--no-default-features");
    }
    let out = cmd.output().ok()?;
    assert!(
        out.status.success(),
        "cargo tree failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    Some(
        String::from_utf8_lossy(&out.stdout)
            .lines()
            .filter_map(|l| l.split_whitespace().next())
            .map(str::to_string)
            .collect(),
    )
}

#[test]
fn the_real_time_core_links_no_script_host_report_or_view() {
    let (Some(full), Some(core)) = (engine_tree(true), engine_tree(false)) else {
        println!("SKIPPED: `cargo` cannot be run here to list the engine's dependencies");
        assert!(
            std::env::var("CI").as_deref() != Ok("true"),
            "CI=true: cargo must run"
        );
        return;
    };
    // The script host, the report's plots, spectra, filters and figures.
    let above = ["rhai", "plotters", "rustfft", "sci-rs", "png"];
    // The listing sees them when they are linked.
    for name in above {
        assert!(
            full.contains(name),
            "{name} not in the full engine's tree: {full:?}"
        );
    }
    let linked: Vec<&str> = above.into_iter().filter(|n| core.contains(*n)).collect();
    assert!(
        linked.is_empty(),
        "the engine without default features links {linked:?}: gate the module that uses it \
         behind the feature of its room (engine/Cargo.toml [features])"
    );
    assert!(core.contains("mpscript-engine") && core.contains("ringbuf"));
}

/// Whether `code` opens a TCP server (a listener, or a connection it was given).
fn serves_tcp(code: &str) -> bool {
    ["TcpListener", "TcpStream", "tungstenite"]
        .iter()
        .any(|n| code.contains(n))
}

#[test]
fn the_engine_carries_no_web_server() {
    // The scan sees one when there is one.
    assert!(serves_tcp("let l = std::net::TcpListener::bind(addr)?;"));
    assert!(!serves_tcp("let s = std::net::UdpSocket::bind(addr)?;"));
    let found: Vec<String> = sources_of("engine")
        .iter()
        .filter(|s| serves_tcp(&s.code))
        .map(|s| s.file.display().to_string())
        .collect();
    assert!(
        found.is_empty(),
        "the engine serves over TCP in {found:?}: a server belongs in a crate above the \
         engine (the live view's is `view/`, the remote-control protocol's `remote/`)"
    );
    let Some(full) = engine_tree(true) else {
        println!("SKIPPED: `cargo` cannot be run here to list the engine's dependencies");
        assert!(
            std::env::var("CI").as_deref() != Ok("true"),
            "CI=true: cargo must run"
        );
        return;
    };
    assert!(
        !full.contains("tungstenite"),
        "the engine links tungstenite: {full:?}"
    );
}
