//! The sandboxed module resolver: `import "name" as m;` finds `name.rhai`
//! only in the script's own folder, the stdlib (built into the binary, or
//! the folder `MPSCRIPT_STDLIB` names), and the folders of `MPSCRIPT_PATH`
//! — in that order. Absolute paths, `..`, and files that resolve (through
//! links) outside those folders are refused.

use super::stdlib;
use rhai::{Dynamic, Engine, EvalAltResult, Module, ModuleResolver, Position, Scope, Shared};
use std::collections::HashMap;
use std::path::{Component, Path, PathBuf};
use std::sync::{Arc, Mutex};

/// An import that was refused or not found (carried in a runtime error).
#[derive(Clone, Debug, PartialEq)]
pub struct ImportError {
    /// The module name as written.
    pub name: String,
    /// What was wrong.
    pub message: String,
    /// What to do.
    pub hint: String,
}

/// Source texts by display name, for error messages.
pub type Sources = Arc<Mutex<HashMap<String, String>>>;

/// A folder searched before the search path while it is set (the folder of
/// a file evaluated into a running program).
pub type FileDir = Arc<Mutex<Option<PathBuf>>>;

/// The folders a script's files are found in: `file_dir` while it is set,
/// then `roots` (imports and data files alike).
pub fn search_roots(file_dir: &FileDir, roots: &[PathBuf]) -> Vec<PathBuf> {
    let front = file_dir.lock().ok().and_then(|d| d.clone());
    front.into_iter().chain(roots.iter().cloned()).collect()
}

/// Deepest chain of imports (a module importing a module importing …):
/// each level evaluates a module inside the one importing it, so this bounds
/// the stack imports take.
pub const MAX_IMPORT_DEPTH: usize = 16;

/// Serves modules from the allowed folders only.
pub struct SandboxResolver {
    roots: Vec<PathBuf>,
    file_dir: FileDir,
    cache: Mutex<HashMap<PathBuf, Shared<Module>>>,
    sources: Sources,
    /// Modules being loaded, outermost first (file, display name): an
    /// import of one of them is a cycle.
    loading: Arc<Mutex<Vec<(PathBuf, String)>>>,
}

/// Pops the module it was made for off the loading stack, however its
/// loading ends.
struct Loading(Arc<Mutex<Vec<(PathBuf, String)>>>);

impl Drop for Loading {
    fn drop(&mut self) {
        if let Ok(mut l) = self.0.lock() {
            l.pop();
        }
    }
}

impl SandboxResolver {
    /// A resolver over `roots` (searched in order), recording module sources in `sources`.
    pub fn new(roots: Vec<PathBuf>, sources: Sources) -> Self {
        SandboxResolver {
            roots,
            file_dir: FileDir::default(),
            cache: Mutex::new(HashMap::new()),
            sources,
            loading: Arc::default(),
        }
    }

    /// Search `dir` first whenever it is set.
    pub fn with_file_dir(mut self, dir: FileDir) -> Self {
        self.file_dir = dir;
        self
    }

    /// The search path: the file's folder while one is set, then the roots.
    pub fn roots(&self) -> Vec<PathBuf> {
        search_roots(&self.file_dir, &self.roots)
    }

    fn path_list(&self) -> String {
        self.roots()
            .iter()
            .map(|r| r.display().to_string())
            .collect::<Vec<_>>()
            .join(", ")
    }

    /// The file a module name stands for, as (canonical file, display
    /// name); a built-in module's "file" is under [`stdlib::BUILTIN`].
    pub fn locate(&self, name: &str) -> Result<(PathBuf, String), ImportError> {
        let rel = Path::new(name);
        if !is_plain_name(name) {
            return Err(ImportError {
                name: name.to_string(),
                message: format!("import \"{name}\" refused: it leaves the module search path"),
                hint: format!(
                    "import a module by name, e.g. import \"paper\" as p; the search path is: {}",
                    self.path_list()
                ),
            });
        }
        let file = if name.ends_with(".rhai") {
            rel.to_path_buf()
        } else {
            PathBuf::from(format!("{name}.rhai"))
        };
        for root in &self.roots() {
            if stdlib::is_builtin(root) {
                if stdlib::get(name).is_some() {
                    let display = Path::new("stdlib").join(&file).display().to_string();
                    return Ok((root.join(&file), display));
                }
                continue;
            }
            match find_in(root, &file) {
                Found::Here(canon, cand) => return Ok((canon, cand.display().to_string())),
                Found::Outside(cand) => {
                    return Err(ImportError {
                        name: name.to_string(),
                        message: format!(
                            "import \"{name}\" refused: {} resolves outside the module search path",
                            cand.display()
                        ),
                        hint: "copy the module into the script's folder or a folder of MPSCRIPT_PATH (or MPSCRIPT_STDLIB)".into(),
                    });
                }
                Found::No => {}
            }
        }
        Err(ImportError {
            name: name.to_string(),
            message: format!("module \"{name}\" not found"),
            hint: format!(
                "searched: {}; put {} in one of them or add its folder to MPSCRIPT_PATH",
                self.path_list(),
                file.display()
            ),
        })
    }
}

/// A relative name made of plain components only (no `..`, no root).
fn is_plain_name(name: &str) -> bool {
    let rel = Path::new(name);
    !(name.is_empty()
        || name.contains('\\')
        || rel.is_absolute()
        || rel.components().any(|c| !matches!(c, Component::Normal(_))))
}

enum Found {
    /// (canonical file, the path as found).
    Here(PathBuf, PathBuf),
    /// The file is there but resolves (through a link) outside the folder.
    Outside(PathBuf),
    No,
}

fn find_in(root: &Path, file: &Path) -> Found {
    let cand = root.join(file);
    if !cand.is_file() {
        return Found::No;
    }
    let (Ok(canon), Ok(root_c)) = (cand.canonicalize(), root.canonicalize()) else {
        return Found::No;
    };
    if canon.starts_with(&root_c) {
        Found::Here(canon, cand)
    } else {
        Found::Outside(cand)
    }
}

/// Why a data file a script names cannot be read.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum DataFileError {
    /// An absolute name, `..` or a backslash.
    #[error("\"{name}\" refused: a script reads files only by a relative name in its own folder or the module search path ({searched})")]
    Refused { name: String, searched: String },
    /// The file resolves (through a link) outside the folders.
    #[error("\"{name}\" refused: {path} resolves outside the script's folder and the module search path")]
    Outside { name: String, path: String },
    /// Not in any of the folders.
    #[error("\"{name}\" not found: searched {searched}; put it beside the script")]
    NotFound { name: String, searched: String },
}

/// A data file a script reads (`trajectory("moves.csv")`): found, by the
/// rules of imports, only in the folders of `roots` (the script's folder and
/// the module search path; the built-in stdlib holds no data).
pub fn locate_data(roots: &[PathBuf], name: &str) -> Result<PathBuf, DataFileError> {
    let folders: Vec<&PathBuf> = roots.iter().filter(|r| !stdlib::is_builtin(r)).collect();
    let searched = folders
        .iter()
        .map(|r| r.display().to_string())
        .collect::<Vec<_>>()
        .join(", ");
    let name_s = name.to_string();
    if !is_plain_name(name) {
        return Err(DataFileError::Refused {
            name: name_s,
            searched,
        });
    }
    for root in folders {
        match find_in(root, Path::new(name)) {
            Found::Here(canon, _) => return Ok(canon),
            Found::Outside(cand) => {
                return Err(DataFileError::Outside {
                    name: name_s,
                    path: cand.display().to_string(),
                })
            }
            Found::No => {}
        }
    }
    Err(DataFileError::NotFound {
        name: name_s,
        searched,
    })
}

fn import_error(e: ImportError, pos: Position) -> Box<EvalAltResult> {
    Box::new(EvalAltResult::ErrorRuntime(Dynamic::from(e), pos))
}

impl ModuleResolver for SandboxResolver {
    fn resolve(
        &self,
        engine: &Engine,
        _source: Option<&str>,
        path: &str,
        pos: Position,
    ) -> Result<Shared<Module>, Box<EvalAltResult>> {
        let (file, display) = self.locate(path).map_err(|e| import_error(e, pos))?;
        if let Some(m) = self.cache.lock().ok().and_then(|c| c.get(&file).cloned()) {
            return Ok(m);
        }
        let _loading = {
            let mut l = self.loading.lock().map_err(|_| {
                import_error(
                    ImportError {
                        name: path.to_string(),
                        message: "the module loader is poisoned".into(),
                        hint: "restart the program".into(),
                    },
                    pos,
                )
            })?;
            if let Some(i) = l.iter().position(|(f, _)| *f == file) {
                let mut names: Vec<&str> = l[i..].iter().map(|(_, d)| d.as_str()).collect();
                names.push(display.as_str());
                return Err(import_error(
                    ImportError {
                        name: path.to_string(),
                        message: format!("import cycle: {}", names.join(" imports ")),
                        hint: "modules may not import each other in a circle: move what both need into a third module".into(),
                    },
                    pos,
                ));
            }
            if l.len() >= MAX_IMPORT_DEPTH {
                return Err(import_error(
                    ImportError {
                        name: path.to_string(),
                        message: format!(
                            "imports nested deeper than {MAX_IMPORT_DEPTH} modules ({} imports {display})",
                            l.last().map_or("", |(_, d)| d.as_str())
                        ),
                        hint: "import what a module needs from the script itself instead of chaining modules".into(),
                    },
                    pos,
                ));
            }
            l.push((file.clone(), display.clone()));
            Loading(self.loading.clone())
        };
        let text = match file.strip_prefix(stdlib::BUILTIN).ok() {
            Some(rel) => Ok(stdlib::get(&rel.to_string_lossy())
                .unwrap_or_default()
                .to_string()),
            None => crate::files::read_text(&file, crate::files::MAX_SCRIPT_BYTES),
        }
        .map_err(|e| {
            import_error(
                ImportError {
                    name: path.to_string(),
                    message: format!("cannot read module {display}: {e}"),
                    hint: "check the file's permissions".into(),
                },
                pos,
            )
        })?;
        let text = match text.strip_prefix('\u{feff}') {
            Some(t) => t.to_string(),
            None => text,
        };
        if let Ok(mut s) = self.sources.lock() {
            s.insert(display.clone(), text.clone());
        }
        let wrap =
            |e: Box<EvalAltResult>| Box::new(EvalAltResult::ErrorInModule(display.clone(), e, pos));
        let mut ast = engine
            .compile(&text)
            .map_err(|e| wrap(Box::new(EvalAltResult::ErrorParsing(*e.0, e.1))))?;
        ast.set_source(display.as_str());
        let module: Shared<Module> = Module::eval_ast_as_new(Scope::new(), &ast, engine)
            .map_err(wrap)?
            .into();
        if let Ok(mut c) = self.cache.lock() {
            c.insert(file, module.clone());
        }
        Ok(module)
    }
}
