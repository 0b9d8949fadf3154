//! Recipe modules on the search path, with their docs: what
//! `mpscript recipes` lists. A module is a `.rhai` file; its `//!` lines are
//! its doc; each `fn` with `///` lines above it is a recipe.

use std::path::{Path, PathBuf};

/// One recipe (a function of a module).
#[derive(Clone, Debug, PartialEq)]
pub struct Recipe {
    /// Function name.
    pub name: String,
    /// Parameter names.
    pub params: Vec<String>,
    /// Its `///` doc, without the slashes.
    pub doc: String,
    /// A call of it as the module's self-test (`demo()`) makes it, when it
    /// does: `figure_eight(40, 2, 2)`.
    pub example: Option<String>,
}

/// One module of recipes.
#[derive(Clone, Debug, PartialEq)]
pub struct RecipeModule {
    /// Import name (`import "NAME" as m;`).
    pub name: String,
    /// The file.
    pub path: PathBuf,
    /// Its `//!` doc.
    pub doc: String,
    /// Its recipes, in file order.
    pub recipes: Vec<Recipe>,
}

/// Parse a module's source text.
pub fn parse(name: &str, path: &Path, text: &str) -> RecipeModule {
    let mut doc = Vec::new();
    let mut pending: Vec<String> = Vec::new();
    let mut recipes = Vec::new();
    for line in text.lines() {
        let l = line.trim();
        if let Some(d) = l.strip_prefix("//!") {
            doc.push(d.trim().to_string());
        } else if let Some(d) = l.strip_prefix("///") {
            pending.push(d.trim().to_string());
        } else if let Some(rest) = l
            .strip_prefix("fn ")
            .or_else(|| l.strip_prefix("private fn ").map(|_| ""))
        {
            if rest.is_empty() {
                pending.clear();
                continue;
            }
            let fname: String = rest
                .chars()
                .take_while(|c| c.is_alphanumeric() || *c == '_')
                .collect();
            let params = rest
                .split_once('(')
                .and_then(|(_, r)| r.split_once(')'))
                .map(|(p, _)| {
                    p.split(',')
                        .map(|s| s.trim().to_string())
                        .filter(|s| !s.is_empty())
                        .collect()
                })
                .unwrap_or_default();
            if !pending.is_empty() {
                recipes.push(Recipe {
                    name: fname,
                    params,
                    doc: pending.join(" "),
                    example: None,
                });
            }
            pending.clear();
        } else if !l.is_empty() {
            pending.clear();
        }
    }
    if let Some(body) = function_body(text, SELF_TEST) {
        for r in recipes.iter_mut().filter(|r| r.name != SELF_TEST) {
            r.example = first_call(body, &r.name);
        }
    }
    RecipeModule {
        name: name.to_string(),
        path: path.to_path_buf(),
        doc: doc.join(" ").trim().to_string(),
        recipes,
    }
}

/// The name of a module's self-test, which calls its recipes.
pub const SELF_TEST: &str = "demo";

/// The text of `fn NAME(...) { ... }`'s body (braces balanced; strings
/// and comments are not told apart, which the stdlib's self-tests never need).
fn function_body<'a>(text: &'a str, name: &str) -> Option<&'a str> {
    let start = text.find(&format!("fn {name}("))?;
    let open = start + text[start..].find('{')?;
    let close = open + closing(&text[open..], '{', '}')?;
    Some(&text[open + 1..close])
}

/// The first call `NAME(...)` in `code` (the name a whole word, the
/// parentheses balanced), as written.
fn first_call(code: &str, name: &str) -> Option<String> {
    let word = |c: char| c.is_alphanumeric() || c == '_';
    let mut from = 0;
    while let Some(k) = code[from..].find(name) {
        let at = from + k;
        let after = at + name.len();
        from = after;
        let part_of_a_word = code[..at]
            .chars()
            .next_back()
            .is_some_and(|c| word(c) || c == '.');
        if part_of_a_word || !code[after..].starts_with('(') {
            continue;
        }
        let close = after + closing(&code[after..], '(', ')')?;
        return Some(code[at..=close].to_string());
    }
    None
}

/// Where the bracket that `text` opens with closes (its byte index).
fn closing(text: &str, open: char, close: char) -> Option<usize> {
    let mut depth = 0usize;
    for (k, c) in text.char_indices() {
        if c == open {
            depth += 1;
        } else if c == close {
            depth = depth.checked_sub(1)?;
            if depth == 0 {
                return Some(k);
            }
        }
    }
    None
}

/// Every module (`*.rhai` with at least one documented recipe) in the
/// folders of `search_path`, sorted by name; the first folder wins a name.
pub fn list(search_path: &[PathBuf]) -> Vec<RecipeModule> {
    let mut out: Vec<RecipeModule> = Vec::new();
    for dir in search_path {
        if super::stdlib::is_builtin(dir) {
            for (name, text) in super::stdlib::MODULES {
                let m = parse(name, &dir.join(format!("{name}.rhai")), text);
                if !m.recipes.is_empty() && !out.iter().any(|o| o.name == m.name) {
                    out.push(m);
                }
            }
            continue;
        }
        let Ok(entries) = std::fs::read_dir(dir) else {
            continue;
        };
        let mut files: Vec<PathBuf> = entries
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|e| e == "rhai"))
            .collect();
        files.sort();
        for f in files {
            let name = f
                .file_stem()
                .map(|s| s.to_string_lossy().to_string())
                .unwrap_or_default();
            if out.iter().any(|m| m.name == name) {
                continue;
            }
            let Ok(text) = std::fs::read_to_string(&f) else {
                continue;
            };
            let m = parse(&name, &f, &text);
            if !m.recipes.is_empty() {
                out.push(m);
            }
        }
    }
    out.sort_by(|a, b| a.name.cmp(&b.name));
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_docs_and_signatures() {
        let m = parse(
            "demo",
            Path::new("demo.rhai"),
            "//! Demo module.\n\n/// Does a thing:\n/// twice.\nfn thing(a, b) {\n  a\n}\n\nfn undocumented() {}\n",
        );
        assert_eq!(m.doc, "Demo module.");
        assert_eq!(
            m.recipes,
            vec![Recipe {
                name: "thing".into(),
                params: vec!["a".into(), "b".into()],
                doc: "Does a thing: twice.".into(),
                example: None,
            }]
        );
    }

    #[test]
    fn the_self_test_gives_each_recipe_an_example() {
        let m = parse(
            "m",
            Path::new("m.rhai"),
            "/// A.\nfn wave(a, f) { sine(#{ amplitude: a, freq: f }) }\n\
             /// B.\nfn big_wave(a) { wave(a, 1) }\n\
             /// C.\nfn unused() { 1 }\n\
             /// Self-test.\nfn demo() {\n    big_wave(3).then(wave(2, max(1, 2)))\n}\n",
        );
        let ex: Vec<Option<&str>> = m.recipes.iter().map(|r| r.example.as_deref()).collect();
        assert_eq!(
            ex,
            [Some("wave(2, max(1, 2))"), Some("big_wave(3)"), None, None]
        );
        // Every stdlib recipe has one.
        for m in list(&[crate::script::config::stdlib_root()]) {
            for r in m.recipes.iter().filter(|r| r.name != SELF_TEST) {
                let e = r
                    .example
                    .as_deref()
                    .unwrap_or_else(|| panic!("{}::{} has no example", m.name, r.name));
                assert!(e.starts_with(&format!("{}(", r.name)), "{e}");
            }
        }
    }

    #[test]
    fn stdlib_is_documented() {
        let mods = list(&[crate::script::config::stdlib_root()]);
        let names: Vec<&str> = mods.iter().map(|m| m.name.as_str()).collect();
        for n in ["paper", "shapes", "tuning"] {
            assert!(names.contains(&n), "{names:?}");
        }
        let paper = mods.iter().find(|m| m.name == "paper").unwrap();
        let r: Vec<&str> = paper.recipes.iter().map(|r| r.name.as_str()).collect();
        assert_eq!(r, ["b1", "b2", "b3", "b3_axis", "b4", "demo"]);
    }
}
