//! The library's modules follow the pipeline: a stage may use the stages below it, never one
//! above (scene → sim → mapping → plan → store → embed → model → train → eval, with the shared
//! utilities at the bottom and the data-stage drivers `factory`/`inspect` between store and
//! embed). Read from the sources: every `crate::<module>` path outside comments and outside
//! `#[cfg(test)]` items (tests may build a procedural house to test a lower stage).

use std::collections::BTreeSet;
use std::path::Path;

/// Each module's rank: a module may import only modules of a lower rank.
const RANKS: &[(&str, u32)] = &[
    ("error", 0),
    ("io", 1),
    ("vocab", 2),
    ("render", 2),
    ("metrics", 2),
    ("scene", 3),
    ("synth", 4),
    ("sim", 5),
    ("mapping", 6),
    ("plan", 7),
    ("store", 8),
    ("factory", 9),
    ("inspect", 9),
    ("embed", 10),
    ("model", 11),
    ("train", 12),
    ("eval", 13),
    ("cli", 14),
];

fn rank(module: &str) -> Option<u32> {
    RANKS.iter().find(|(m, _)| *m == module).map(|r| r.1)
}

/// The source with comments and `#[cfg(test)]` items blanked out.
fn code_outside_tests(src: &str) -> String {
    let mut out = String::new();
    let mut skipping = false;
    let mut depth = 0i32;
    let mut opened = false;
    for line in src.lines() {
        let code = line.split("//").next().unwrap_or("");
        if !skipping && code.trim_start().starts_with("#[cfg(test)]") {
            (skipping, depth, opened) = (true, 0, false);
            continue;
        }
        if skipping {
            for ch in code.chars() {
                match ch {
                    '{' => (depth, opened) = (depth + 1, true),
                    '}' => depth -= 1,
                    _ => {}
                }
            }
            // the item ends where its braces close (a `mod`/`fn`) or at a `;` (a `use`)
            if (opened && depth <= 0) || (!opened && code.trim_end().ends_with(';')) {
                skipping = false;
            }
            continue;
        }
        out.push_str(code);
        out.push('\n');
    }
    out
}

/// The top-level modules a source names through `crate::`, `crate::{a, b::c}` included.
fn imported_modules(code: &str) -> BTreeSet<String> {
    let mut found = BTreeSet::new();
    let ident = |s: &str| s.chars().take_while(|c| c.is_ascii_alphanumeric() || *c == '_').collect::<String>();
    for (i, _) in code.match_indices("crate::") {
        let before = code[..i].chars().next_back();
        if before.is_some_and(|c| c.is_ascii_alphanumeric() || c == '_' || c == '$') {
            continue; // `ovexp_crate::`, `$crate::`
        }
        let rest = &code[i + "crate::".len()..];
        if let Some(group) = rest.strip_prefix('{') {
            let body = &group[..group.find('}').unwrap_or(group.len())];
            for item in body.split(',') {
                found.insert(ident(item.trim()));
            }
        } else {
            found.insert(ident(rest));
        }
    }
    found.retain(|m| !m.is_empty() && m.chars().next().is_some_and(|c| c.is_ascii_lowercase()));
    found
}

/// `(file, module, imported module)` for every import of a module not below the file's own.
fn upward_imports(src_root: &Path) -> Vec<String> {
    let files = crate::util::files_with_extension(src_root, "rs");
    let mut bad = Vec::new();
    for f in files {
        let rel = f.strip_prefix(src_root).unwrap();
        let first = rel.components().next().unwrap().as_os_str().to_string_lossy().into_owned();
        if first == "bin" || first == "lib.rs" {
            continue;
        }
        let module = first.trim_end_matches(".rs").to_string();
        let own = rank(&module).unwrap_or_else(|| panic!("module {module} ({}) has no rank in tests/it/layering.rs: give it one", f.display()));
        let code = code_outside_tests(&std::fs::read_to_string(&f).unwrap());
        for m in imported_modules(&code) {
            if m == module {
                continue;
            }
            match rank(&m) {
                Some(r) if r < own => {}
                Some(_) => bad.push(format!("{}: {module} imports {m} (a stage at or above it)", rel.display())),
                None => bad.push(format!("{}: {module} imports crate::{m}, which has no rank", rel.display())),
            }
        }
    }
    bad
}

#[test]
fn no_stage_imports_a_stage_above_it() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let bad = upward_imports(&src);
    assert!(bad.is_empty(), "imports against the pipeline order:\n{}", bad.join("\n"));
}

/// Training never uses evaluation, and neither reaches into the map factory: what they read of
/// a dataset (its generation config) lives in `store`.
#[test]
fn train_does_not_use_eval_and_neither_uses_the_factory() {
    for (stage, banned) in [("train", &["eval", "factory"][..]), ("eval", &["factory"][..])] {
        for f in crate::util::files_with_extension(&Path::new(env!("CARGO_MANIFEST_DIR")).join("src").join(stage), "rs") {
            let code = code_outside_tests(&std::fs::read_to_string(&f).unwrap());
            for b in banned {
                assert!(!imported_modules(&code).contains(*b), "{} uses crate::{b}", f.display());
            }
        }
    }
}

#[test]
fn the_checker_finds_an_upward_import_and_ignores_comments_and_tests() {
    let dir = tempfile::tempdir().unwrap();
    let src = dir.path();
    std::fs::create_dir_all(src.join("scene")).unwrap();
    std::fs::write(
        src.join("scene/mod.rs"),
        "//! [`crate::eval`] in a doc comment\nuse crate::{Error, vocab::Vocabulary};\nfn f() { let _ = crate::mapping::CategoricalMap::new; } // crate::train\n\
         #[cfg(test)]\nmod tests {\n    use crate::synth;\n    fn g() { crate::eval::x(); }\n}\n",
    )
    .unwrap();
    std::fs::write(src.join("eval.rs"), "use crate::scene::Scene;\n#[cfg(test)]\nuse crate::cli;\n").unwrap();
    let bad = upward_imports(src);
    assert_eq!(bad, vec!["scene/mod.rs: scene imports mapping (a stage at or above it)".to_string()]);
}
