//! `mpscript recipes [MODULE]`: the recipe modules on the search path
//! (script folder, the stdlib — built in, or `MPSCRIPT_STDLIB` —,
//! `MPSCRIPT_PATH`) and their documented recipes.

use crate::common::Failure;
use clap::Args;
use engine::script::recipes;
use engine::script::recipes::SELF_TEST;
use engine::script::ScriptConfig;

/// List recipe modules and their recipes.
#[derive(Args, Debug)]
pub struct RecipesArgs {
    /// Show only this module (e.g. `paper`).
    pub module: Option<String>,
}

pub fn run(args: &RecipesArgs) -> Result<(), Failure> {
    let cfg = ScriptConfig::for_script_dir(Some(".".into()));
    let mods = recipes::list(&cfg.search_path);
    let shown: Vec<_> = mods
        .iter()
        .filter(|m| args.module.as_deref().is_none_or(|n| n == m.name))
        .collect();
    if shown.is_empty() {
        let have: Vec<&str> = mods.iter().map(|m| m.name.as_str()).collect();
        let path: Vec<String> = cfg
            .search_path
            .iter()
            .map(|p| p.display().to_string())
            .collect();
        return Err(Failure::Setup(match &args.module {
            Some(n) => format!(
                "no recipe module \"{n}\"{} (modules: {}); searched {}",
                engine::script::value::closest(n, have.iter().copied())
                    .map(|c| format!(": did you mean \"{c}\"?"))
                    .unwrap_or_default(),
                have.join(", "),
                path.join(", ")
            ),
            None => format!("no recipe modules found in {}", path.join(", ")),
        }));
    }
    for m in shown {
        let place = match m.path.parent() {
            Some(dir) if engine::script::stdlib::is_builtin(dir) => "built in".to_string(),
            _ => m.path.display().to_string(),
        };
        println!("{}  ({place})", m.name);
        if !m.doc.is_empty() {
            println!("  {}", m.doc);
        }
        println!("  import \"{}\" as {};", m.name, m.name);
        // `demo()` is each module's self-test, not a recipe: named last.
        for r in m.recipes.iter().filter(|r| r.name != SELF_TEST) {
            println!("  {}::{}({})", m.name, r.name, r.params.join(", "));
            println!("      {}", r.doc);
            if let Some(e) = &r.example {
                println!("      e.g. {}::{e}", m.name);
            }
        }
        if let Some(r) = m.recipes.iter().find(|r| r.name == SELF_TEST) {
            println!("  self-test: {}::{SELF_TEST}()", m.name);
            println!("      {}", r.doc);
        }
        println!();
    }
    Ok(())
}
