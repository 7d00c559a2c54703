//! `cargo xtask tidy` (part of `test`): the structural rules a compiler does not check,
//! as rust-analyzer's tidy tests keep them.
//!
//! - Layers: in a layered crate ([`LAYERED`]), a module imports only modules of lower
//!   layers (`crate::x` paths in code, comments aside); two modules of one layer do not
//!   import each other. A crate-root re-export (`crate::Volume`) counts as the module
//!   that defines it; other crate-root names are errors.
//! - Docs: every Rust file starts with `//!` docs saying what it is for.
//! - Size: no Rust file is longer than [`MAX_LINES`] lines unless [`LONG_FILES`] says
//!   why it may be.
//! - The README's Rust example is the lines of [`README_EXAMPLE`] between its
//!   `// README start` and `// README end` markers, which CI builds.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{Result, bail};

/// Longest a Rust file may be without an entry in [`LONG_FILES`].
pub(crate) const MAX_LINES: usize = 1000;

/// Files allowed over [`MAX_LINES`], each with the reason; an entry whose file has come
/// under the limit is an error too, so the list only shrinks.
const LONG_FILES: &[(&str, &str)] = &[
    (
        "crates/render/src/renderer.rs",
        "the wgpu renderer: pipelines, passes and the debug views' uniforms in one \
         place",
    ),
    (
        "crates/runtime/tests/sampling.rs",
        "the sampling suite: analytic fields, continuity walks, cursors and \
         property tests share its helpers",
    ),
];

/// The example whose marked lines the README shows.
const README_EXAMPLE: &str = "crates/runtime/examples/game_loop.rs";

/// A crate whose top-level modules are layers: each may import only those before it.
pub(crate) struct Layered {
    /// The crate's `src` folder, from the repository root.
    pub(crate) src: &'static str,
    /// Layers, lowest first; each a list of the top-level modules in it (`lib` is the
    /// crate root).
    pub(crate) layers: &'static [&'static [&'static str]],
    /// Crate-root re-exports code may name as `crate::Name`, each with the module that
    /// defines it (whose layer the use is checked against).
    pub(crate) root_items: &'static [(&'static str, &'static str)],
}

/// The layered crates.
pub(crate) const LAYERED: &[Layered] = &[
    Layered {
        src: "crates/bake/src",
        layers: &[
            &["error"],
            &["control"],
            &["scene"],
            &["accel"],
            &["trace"],
            &["fixup"],
            &["place", "prt"],
            &["config"],
            &["tiles"],
            &["lib"],
        ],
        root_items: &[("BakeError", "error")],
    },
    Layered {
        src: "crates/runtime/src",
        layers: &[
            &["error"],
            &["hermite"],
            &["stencil"],
            &["volume"],
            &["simd"],
            &["locate"],
            &["kernel"],
            &["mode"],
            &["cursor", "prefetch"],
            &["query"],
            &["batch"],
            &["object"],
            &["path"],
            &["prt"],
            &["set", "blend"],
            &["lib"],
        ],
        root_items: &[
            ("RuntimeError", "error"),
            ("Mode", "mode"),
            ("Stencil", "stencil"),
            ("StencilOf", "stencil"),
            ("MAX_STENCIL", "stencil"),
            ("MAX_LINKS", "stencil"),
            ("Volume", "volume"),
            ("Leaf", "locate"),
            ("Cursor", "cursor"),
            ("Fallback", "query"),
            ("ObjectLighting", "object"),
            ("ObjectConstants", "object"),
            ("PathLighting", "path"),
            ("PrtObject", "prt"),
            ("PrtLighting", "prt"),
            ("PrtConstants", "prt"),
            ("VolumeSet", "set"),
            ("VolumeBlend", "blend"),
        ],
    },
];

/// Runs every check on the repository at `root`.
pub(crate) fn run(root: &Path) -> Result<()> {
    let mut problems = Vec::new();
    for crate_ in LAYERED {
        problems.extend(check_layers(root, crate_)?);
    }
    problems.extend(check_docs_and_sizes(root, LONG_FILES)?);
    problems.extend(check_readme_example(
        &std::fs::read_to_string(root.join("README.md"))?,
        &std::fs::read_to_string(root.join(README_EXAMPLE))?,
    ));
    if !problems.is_empty() {
        for p in &problems {
            eprintln!("tidy: {p}");
        }
        bail!("{} tidy problem(s)", problems.len());
    }
    eprintln!("xtask: tidy: layers, module docs and file sizes are in order");
    Ok(())
}

/// Every `.rs` file under `dir`, sorted.
fn rust_files(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        let Ok(entries) = std::fs::read_dir(&d) else {
            continue;
        };
        for e in entries {
            let path = e?.path();
            let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("");
            if path.is_dir() {
                // Build outputs and the fuzzer's own workspace are not the project's code.
                if name != "target" && name != "fuzz" && !name.starts_with('.') {
                    stack.push(path);
                }
            } else if name.ends_with(".rs") {
                out.push(path);
            }
        }
    }
    out.sort();
    Ok(out)
}

/// The top-level module a file of `src` belongs to: `scene/sky.rs` → `scene`,
/// `control.rs` → `control`, `lib.rs` → `lib`.
fn module_of(src: &Path, file: &Path) -> Option<String> {
    let rel = file.strip_prefix(src).ok()?;
    let first = rel.components().next()?.as_os_str().to_str()?;
    Some(first.strip_suffix(".rs").unwrap_or(first).to_owned())
}

/// The names `crate::` paths in `line` start with: `crate::a::b` gives `a`,
/// `crate::{a::x, b}` gives `a` and `b`.
fn crate_paths(line: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut rest = line;
    while let Some(at) = rest.find("crate::") {
        // `irv_crate::` or `my_crate::` are not this crate.
        let before = rest[..at].chars().next_back();
        rest = &rest[at + "crate::".len()..];
        if before.is_some_and(|c| c.is_alphanumeric() || c == '_') {
            continue;
        }
        if let Some(group) = rest.strip_prefix('{') {
            let end = group.find('}').unwrap_or(group.len());
            for part in group[..end].split(',') {
                let name: String = part
                    .trim()
                    .chars()
                    .take_while(|c| c.is_alphanumeric() || *c == '_')
                    .collect();
                if !name.is_empty() {
                    out.push(name);
                }
            }
        } else {
            let name: String = rest
                .chars()
                .take_while(|c| c.is_alphanumeric() || *c == '_')
                .collect();
            if !name.is_empty() {
                out.push(name);
            }
        }
    }
    out
}

/// The layer rule for one crate; each problem names the file, line and both modules.
pub(crate) fn check_layers(root: &Path, crate_: &Layered) -> Result<Vec<String>> {
    let src = root.join(crate_.src);
    let rank: BTreeMap<&str, usize> = crate_
        .layers
        .iter()
        .enumerate()
        .flat_map(|(r, mods)| mods.iter().map(move |m| (*m, r)))
        .collect();
    let mut problems = Vec::new();
    for file in rust_files(&src)? {
        let shown = file
            .strip_prefix(root)
            .unwrap_or(&file)
            .display()
            .to_string();
        let Some(module) = module_of(&src, &file) else {
            continue;
        };
        let Some(&mine) = rank.get(module.as_str()) else {
            problems.push(format!(
                "{shown}: module `{module}` is in no layer of {} (add it to tidy's LAYERED)",
                crate_.src
            ));
            continue;
        };
        let text = std::fs::read_to_string(&file)?;
        for (n, line) in text.lines().enumerate() {
            if line.trim_start().starts_with("//") {
                continue;
            }
            for used in crate_paths(line) {
                if used == module {
                    continue;
                }
                let defined_in = crate_
                    .root_items
                    .iter()
                    .find(|(item, _)| *item == used)
                    .map_or(used.as_str(), |(_, module)| *module);
                if defined_in == module {
                    continue;
                }
                let target = match rank.get(defined_in) {
                    Some(&r) => r,
                    None => {
                        problems.push(format!(
                            "{shown}:{}: `crate::{used}` is a crate-root name: import it \
                             from the module that defines it",
                            n + 1
                        ));
                        continue;
                    }
                };
                if target >= mine {
                    let how = if target == mine {
                        "a module of the same layer"
                    } else {
                        "a higher layer"
                    };
                    problems.push(format!(
                        "{shown}:{}: `{module}` imports `{used}` (of `{defined_in}`), {how} \
                         (layers, lowest first: {})",
                        n + 1,
                        crate_
                            .layers
                            .iter()
                            .map(|l| l.join(" "))
                            .collect::<Vec<_>>()
                            .join(" < ")
                    ));
                }
            }
        }
    }
    Ok(problems)
}

/// Module docs and file sizes over `crates/` and `xtask/`, with `long` the allowed long
/// files.
pub(crate) fn check_docs_and_sizes(root: &Path, long: &[(&str, &str)]) -> Result<Vec<String>> {
    let mut problems = Vec::new();
    let mut files = rust_files(&root.join("crates"))?;
    files.extend(rust_files(&root.join("xtask"))?);
    let mut long_seen = Vec::new();
    for file in files {
        let shown = file
            .strip_prefix(root)
            .unwrap_or(&file)
            .to_string_lossy()
            .replace('\\', "/");
        let text = std::fs::read_to_string(&file)?;
        let first = text.lines().find(|l| !l.trim().is_empty()).unwrap_or("");
        if !first.starts_with("//!") {
            problems.push(format!(
                "{shown}: no module docs (start the file with `//!` saying what it is for)"
            ));
        }
        let lines = text.lines().count();
        let allowed = long.iter().any(|(f, _)| *f == shown);
        if allowed {
            long_seen.push(shown.clone());
        }
        if lines > MAX_LINES && !allowed {
            problems.push(format!(
                "{shown}: {lines} lines, over {MAX_LINES}: split it by concern, or add it \
                 to tidy's LONG_FILES with the reason"
            ));
        }
        if lines <= MAX_LINES && allowed {
            problems.push(format!(
                "{shown}: {lines} lines, no longer over {MAX_LINES}: remove it from tidy's \
                 LONG_FILES"
            ));
        }
    }
    for (f, _) in long {
        if !long_seen.iter().any(|s| s == f) {
            problems.push(format!("{f}: in tidy's LONG_FILES but not found"));
        }
    }
    Ok(problems)
}

/// The README's first ```` ```rust ```` block against the example's marked lines (both
/// without their common indentation).
pub(crate) fn check_readme_example(readme: &str, example: &str) -> Vec<String> {
    fn dedent(lines: &[&str]) -> Vec<String> {
        let indent = lines
            .iter()
            .filter(|l| !l.trim().is_empty())
            .map(|l| l.len() - l.trim_start().len())
            .min()
            .unwrap_or(0);
        lines
            .iter()
            .map(|l| l.get(indent..).unwrap_or("").trim_end().to_owned())
            .collect()
    }
    let block: Vec<&str> = readme
        .lines()
        .skip_while(|l| l.trim() != "```rust")
        .skip(1)
        .take_while(|l| l.trim() != "```")
        .collect();
    let marked: Vec<&str> = example
        .lines()
        .skip_while(|l| l.trim() != "// README start")
        .skip(1)
        .take_while(|l| l.trim() != "// README end")
        .collect();
    if block.is_empty() || marked.is_empty() {
        return vec![format!(
            "README.md has no ```rust block or {README_EXAMPLE} no `// README start` / \
             `// README end` lines"
        )];
    }
    let (block, marked) = (dedent(&block), dedent(&marked));
    match block.iter().zip(&marked).position(|(a, b)| a != b) {
        None if block.len() == marked.len() => Vec::new(),
        at => {
            let at = at.unwrap_or(block.len().min(marked.len()));
            vec![format!(
                "README.md's Rust example differs from {README_EXAMPLE} at its line {}: \
                 `{}` against `{}` (copy the marked lines into the README)",
                at + 1,
                block.get(at).map_or("(end)", String::as_str),
                marked.get(at).map_or("(end)", String::as_str)
            )]
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A throwaway repository layout under the system's temp folder.
    struct Tree(PathBuf);

    impl Tree {
        fn new(name: &str) -> Self {
            let dir = std::env::temp_dir().join(format!("irv-tidy-{name}-{}", std::process::id()));
            let _ = std::fs::remove_dir_all(&dir);
            std::fs::create_dir_all(&dir).unwrap();
            Tree(dir)
        }

        fn write(&self, path: &str, text: &str) {
            let p = self.0.join(path);
            std::fs::create_dir_all(p.parent().unwrap()).unwrap();
            std::fs::write(p, text).unwrap();
        }
    }

    impl Drop for Tree {
        fn drop(&mut self) {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }

    const TOY: Layered = Layered {
        src: "crates/toy/src",
        layers: &[&["error"], &["scene"], &["place", "prt"], &["lib"]],
        root_items: &[("ToyError", "error"), ("Grid", "place")],
    };

    #[test]
    fn crate_paths_are_found_in_every_form() {
        assert_eq!(crate_paths("use crate::scene::Scene;"), ["scene"]);
        assert_eq!(
            crate_paths("use crate::{place::grid, prt, ToyError};"),
            ["place", "prt", "ToyError"]
        );
        assert_eq!(crate_paths("let x = crate::a::f(crate::b::G);"), ["a", "b"]);
        assert!(crate_paths("use irv_crate::x; use other_crate::y;").is_empty());
    }

    #[test]
    fn a_lower_layer_importing_an_upper_one_fails() {
        let t = Tree::new("upward");
        t.write(
            "crates/toy/src/lib.rs",
            "//! Root.\npub mod scene;\npub mod place;\n",
        );
        t.write(
            "crates/toy/src/scene/mod.rs",
            "//! Scene.\nuse crate::ToyError;\n// crate::place in a comment is fine.\n",
        );
        t.write(
            "crates/toy/src/place/grid.rs",
            "//! Grid.\nuse crate::scene::Scene;\n",
        );
        assert!(check_layers(&t.0, &TOY).unwrap().is_empty());
        // The planted violation: the scene reaches up into placement.
        t.write(
            "crates/toy/src/scene/mod.rs",
            "//! Scene.\nuse crate::place::grid::Grid;\n",
        );
        let problems = check_layers(&t.0, &TOY).unwrap();
        assert_eq!(problems.len(), 1, "{problems:?}");
        assert!(
            problems[0].contains("scene/mod.rs:2") && problems[0].contains("a higher layer"),
            "{problems:?}"
        );
    }

    #[test]
    fn siblings_of_one_layer_and_root_reexports_fail() {
        let t = Tree::new("siblings");
        t.write(
            "crates/toy/src/prt/mod.rs",
            "//! PRT.\nuse crate::place::grid;\n",
        );
        t.write(
            "crates/toy/src/place/mod.rs",
            "//! Place.\nuse crate::Scene;\n",
        );
        t.write("crates/toy/src/extra.rs", "//! Not in a layer.\n");
        let problems = check_layers(&t.0, &TOY).unwrap();
        assert_eq!(problems.len(), 3, "{problems:?}");
        assert!(
            problems
                .iter()
                .any(|p| p.contains("extra.rs") && p.contains("no layer"))
        );
        assert!(
            problems
                .iter()
                .any(|p| p.contains("a module of the same layer"))
        );
        assert!(problems.iter().any(|p| p.contains("crate-root name")));
    }

    #[test]
    fn the_readme_example_must_match_the_built_one() {
        let example = "fn main() {\n    // README start\n    let a = 1;\n    if a > 0 {\n        run(a);\n    // README end\n}\n";
        let readme = "# X\n\n```rust\nlet a = 1;\nif a > 0 {\n    run(a);\n```\n";
        assert!(check_readme_example(readme, example).is_empty());
        let drifted = readme.replace("run(a)", "run(a + 1)");
        let problems = check_readme_example(&drifted, example);
        assert!(
            problems.len() == 1 && problems[0].contains("line 3"),
            "{problems:?}"
        );
        assert_eq!(check_readme_example("no code", example).len(), 1);
    }

    #[test]
    fn undocumented_and_long_files_fail() {
        let t = Tree::new("docs");
        t.write("crates/a/src/lib.rs", "//! Docs.\n");
        t.write("xtask/src/main.rs", "//! Docs.\n");
        assert!(check_docs_and_sizes(&t.0, &[]).unwrap().is_empty());
        t.write("crates/a/src/bare.rs", "\nfn f() {}\n");
        let long = format!("//! Long.\n{}", "fn f() {}\n".repeat(MAX_LINES));
        t.write("crates/a/src/long.rs", &long);
        t.write("crates/a/src/allowed.rs", &long);
        let problems =
            check_docs_and_sizes(&t.0, &[("crates/a/src/allowed.rs", "a reason")]).unwrap();
        assert_eq!(problems.len(), 2, "{problems:?}");
        assert!(
            problems
                .iter()
                .any(|p| p.contains("bare.rs") && p.contains("no module docs"))
        );
        assert!(
            problems
                .iter()
                .any(|p| p.contains("long.rs") && p.contains("over"))
        );
        // An exception whose file has shrunk is stale.
        let stale = check_docs_and_sizes(&t.0, &[("crates/a/src/lib.rs", "once long")]).unwrap();
        assert!(
            stale.iter().any(|p| p.contains("no longer over")),
            "{stale:?}"
        );
    }
}
