//! The direction of dependency of design.md, checked on the source text: the physics
//! (`src/plant/`), the controller (`src/controller/`), the estimator (`src/estimation/`) and
//! the integrators (`src/solver/`) never name the FMI layer (`fmi2`), the bindings and their
//! registry (`fmus`, formerly `models`) or the generated variable indices (`plant_vars`,
//! `controller_vars`, an `include!` of `OUT_DIR`); the controller and the estimator never
//! name the plant; the FMI layer names no model except the registry's `crate::fmus::MODELS`.
//!
//! A module is "named" when its identifier is a path segment (next to `::`) or appears in a
//! `use` item; comments and string literals do not count, and a local variable called
//! `models` is not a path.

use std::fs;
use std::path::{Path, PathBuf};

#[derive(Debug, Clone, PartialEq, Eq)]
enum Tok {
    Ident(String),
    Punct(&'static str),
    Other(char),
}

/// Rust source without comments, string and character literals, as tokens (with the line).
fn tokens(src: &str) -> Vec<(Tok, usize)> {
    let c: Vec<char> = src.chars().collect();
    let mut out = Vec::new();
    let (mut k, mut line) = (0usize, 1usize);
    let at = |k: usize| c.get(k).copied().unwrap_or('\0');
    let ident_start = |ch: char| ch == '_' || ch.is_alphabetic();
    let ident_cont = |ch: char| ch == '_' || ch.is_alphanumeric();
    while k < c.len() {
        let ch = c[k];
        if ch == '\n' {
            line += 1;
            k += 1;
        } else if ch.is_whitespace() {
            k += 1;
        } else if ch == '/' && at(k + 1) == '/' {
            while k < c.len() && c[k] != '\n' {
                k += 1;
            }
        } else if ch == '/' && at(k + 1) == '*' {
            let mut depth = 0;
            while k < c.len() {
                if c[k] == '/' && at(k + 1) == '*' {
                    depth += 1;
                    k += 2;
                } else if c[k] == '*' && at(k + 1) == '/' {
                    depth -= 1;
                    k += 2;
                    if depth == 0 {
                        break;
                    }
                } else {
                    line += usize::from(c[k] == '\n');
                    k += 1;
                }
            }
        } else if (ch == 'r' || (ch == 'b' && at(k + 1) == 'r'))
            && matches!(at(k + 1 + usize::from(ch == 'b')), '"' | '#')
            && {
                // raw string r"..", r#".."#, br".."
                let mut j = k + 1 + usize::from(ch == 'b');
                while at(j) == '#' {
                    j += 1;
                }
                at(j) == '"'
            }
        {
            let mut j = k + 1 + usize::from(ch == 'b');
            let mut hashes = 0;
            while at(j) == '#' {
                hashes += 1;
                j += 1;
            }
            j += 1;
            loop {
                if j >= c.len() {
                    break;
                }
                if c[j] == '"' && (1..=hashes).all(|h| at(j + h) == '#') {
                    j += 1 + hashes;
                    break;
                }
                line += usize::from(c[j] == '\n');
                j += 1;
            }
            k = j;
        } else if ch == '"' || (ch == 'b' && at(k + 1) == '"') {
            let mut j = k + 1 + usize::from(ch == 'b');
            while j < c.len() && c[j] != '"' {
                if c[j] == '\\' {
                    j += 1;
                }
                line += usize::from(at(j) == '\n');
                j += 1;
            }
            k = j + 1;
        } else if ch == '\'' {
            // a character literal ('x', '\n', '\u{..}') or a lifetime ('a)
            if at(k + 1) == '\\' {
                let mut j = k + 2;
                while j < c.len() && c[j] != '\'' {
                    j += 1;
                }
                k = j + 1;
            } else if at(k + 2) == '\'' {
                k += 3;
            } else {
                k += 1;
            }
        } else if ident_start(ch) {
            let mut j = k;
            while j < c.len() && ident_cont(c[j]) {
                j += 1;
            }
            out.push((Tok::Ident(c[k..j].iter().collect()), line));
            k = j;
        } else if ch.is_ascii_digit() {
            while k < c.len() && ident_cont(c[k]) {
                k += 1;
            }
        } else if ch == ':' && at(k + 1) == ':' {
            out.push((Tok::Punct("::"), line));
            k += 2;
        } else {
            out.push((Tok::Other(ch), line));
            k += 1;
        }
    }
    out
}

/// Lines where `src` names one of `forbidden` as a module (see the module docs), and
/// where it `include!`s generated code when `no_include`. `allowed` lists whole paths that
/// are fine (`crate::fmus::MODELS`), as token sequences.
fn violations(src: &str, forbidden: &[&str], no_include: bool, allowed: &[&[&str]]) -> Vec<String> {
    let t = tokens(src);
    let is = |k: usize, s: &str| match t.get(k).map(|x| &x.0) {
        Some(Tok::Ident(i)) => i == s,
        Some(Tok::Punct(p)) => *p == s,
        Some(Tok::Other(c)) => c.to_string() == s,
        None => false,
    };
    let matches_at = |k: usize, path: &[&str]| path.iter().enumerate().all(|(d, s)| is(k + d, s));
    let mut out = Vec::new();
    let mut in_use = false;
    for (k, (tok, line)) in t.iter().enumerate() {
        match tok {
            Tok::Ident(id) if id == "use" => in_use = true,
            Tok::Other(';') => in_use = false,
            Tok::Ident(id) if forbidden.contains(&id.as_str()) => {
                let path_segment = (k > 0 && is(k - 1, "::")) || is(k + 1, "::");
                let excused = allowed.iter().any(|path| {
                    path.iter()
                        .position(|s| s == id)
                        .is_some_and(|pos| k >= pos && matches_at(k - pos, path))
                });
                if (path_segment || in_use) && !excused {
                    out.push(format!("line {line}: names `{id}`"));
                }
            }
            Tok::Ident(id) if no_include && id == "include" && is(k + 1, "!") => {
                out.push(format!("line {line}: include! (generated code)"));
            }
            _ => {}
        }
    }
    out
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let mut entries: Vec<_> = fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.expect("dir entry").path())
        .collect();
    entries.sort();
    for p in entries {
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// Checks every file of `layer` (a folder under `src/`); returns the number of files read.
fn check_layer(layer: &str, forbidden: &[&str], no_include: bool, allowed: &[&[&str]]) -> usize {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("src")
        .join(layer);
    let mut files = Vec::new();
    rust_files(&dir, &mut files);
    let mut bad = Vec::new();
    for f in &files {
        let src = fs::read_to_string(f).unwrap_or_else(|e| panic!("{}: {e}", f.display()));
        for v in violations(&src, forbidden, no_include, allowed) {
            bad.push(format!("{}: {v}", f.display()));
        }
    }
    assert!(
        bad.is_empty(),
        "src/{layer}/ must not name {forbidden:?}:\n{}",
        bad.join("\n")
    );
    files.len()
}

/// The FMI layer, the bindings with their registry, the generated indices.
const FMI_SIDE: [&str; 5] = ["fmi2", "fmus", "models", "plant_vars", "controller_vars"];

fn with(extra: &[&'static str]) -> Vec<&'static str> {
    FMI_SIDE.iter().chain(extra).copied().collect()
}

#[test]
fn physics_controller_estimation_and_solver_do_not_name_the_fmi_side() {
    let n = check_layer("plant", &with(&["controller", "estimation"]), true, &[])
        + check_layer("controller", &with(&["plant"]), true, &[])
        + check_layer("estimation", &with(&["plant", "controller"]), true, &[])
        + check_layer(
            "solver",
            &with(&["plant", "controller", "estimation"]),
            true,
            &[],
        );
    // the walk found the component files (a wrong folder would pass vacuously)
    assert!(n >= 40, "only {n} source files found");
}

#[test]
fn the_fmi_layer_names_no_model_but_the_registry() {
    let n = check_layer(
        "fmi2",
        &[
            "plant",
            "controller",
            "estimation",
            "solver",
            "fmus",
            "models",
            "plant_vars",
            "controller_vars",
        ],
        false,
        &[&["crate", "::", "fmus", "::", "MODELS"]],
    );
    assert!(n > 10, "only {n} source files found");
}

#[test]
fn the_checker_sees_paths_and_ignores_comments_strings_and_locals() {
    let f = FMI_SIDE;
    let bad = |src: &str| violations(src, &f, true, &[]).len();
    assert_eq!(bad("use crate::fmi2::model::VarStore;"), 1);
    assert_eq!(bad("use crate::{fmi2, solver};"), 1);
    assert_eq!(bad("use crate::fmus::plant_vars::{b, i, r};"), 2);
    assert_eq!(bad("fn f() { let x = super::super::models::PLANT; }"), 1);
    assert_eq!(
        bad("include!(concat!(env!(\"OUT_DIR\"), \"/DctPlant_vars.rs\"));"),
        1
    );
    assert_eq!(
        bad("// use crate::fmi2::model::VarStore;\n/* crate::fmus */"),
        0
    );
    assert_eq!(
        bad("let s = \"crate::fmi2\"; let r = r#\"fmus::x\"#; let c = '\"';"),
        0
    );
    assert_eq!(
        bad("fn f<'a>(models: &'a [u8]) -> usize { models.len() }"),
        0
    );
    let allowed: &[&[&str]] = &[&["crate", "::", "fmus", "::", "MODELS"]];
    assert_eq!(
        violations("let all = crate::fmus::MODELS;", &f, false, allowed).len(),
        0
    );
    assert_eq!(
        violations("let p = crate::fmus::PLANT;", &f, false, allowed).len(),
        1
    );
}
