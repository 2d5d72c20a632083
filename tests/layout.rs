//! The code's layout holds to ARCHITECTURE.md's rules: no function of the
//! shipped code (the binaries' and the crates' sources, their unit tests
//! left out) runs past 80 lines; no subcommand's module reaches into
//! another's; no module is compiled twice through `#[path]`.

mod common;

use common::root;
use std::path::{Path, PathBuf};

/// The longest a shipped function may be, in lines.
const FUNCTION_LINES_MAX: usize = 80;

/// The modules of `src/` that are `convoy` subcommands. What two of them
/// share lives elsewhere (a module that is no subcommand, or a crate).
const SUBCOMMANDS: [&str; 9] =
    ["analyze", "bag_cmd", "bench", "keystore_cmd", "launch", "play", "record", "sim_cmd", "sweep"];

/// Every `.rs` file below `dir`, sorted.
fn rust_files(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut dirs = vec![dir.to_path_buf()];
    while let Some(d) = dirs.pop() {
        for entry in std::fs::read_dir(&d).unwrap_or_else(|e| panic!("{}: {e}", d.display())) {
            let path = entry.expect("entry").path();
            if path.is_dir() {
                dirs.push(path);
            } else if path.extension().is_some_and(|e| e == "rs") {
                out.push(path);
            }
        }
    }
    out.sort();
    out
}

/// The shipped sources: `src/` and each crate's `src/`.
fn shipped_sources() -> Vec<PathBuf> {
    let mut files = rust_files(&root().join("src"));
    for krate in std::fs::read_dir(root().join("crates")).expect("crates/") {
        let src = krate.expect("entry").path().join("src");
        if src.is_dir() {
            files.extend(rust_files(&src));
        }
    }
    files
}

/// `src` with its comments, strings and character literals blanked out,
/// line for line (newlines kept), so that only code's braces and words count.
fn code_only(src: &str) -> String {
    let chars: Vec<char> = src.chars().collect();
    let mut out = String::with_capacity(src.len());
    let mut i = 0;
    // Keeps the newlines of chars[from..to] and nothing else.
    let keep_lines = |out: &mut String, from: usize, to: usize| {
        out.extend(chars[from..to.min(chars.len())].iter().filter(|&&c| c == '\n'));
    };
    while i < chars.len() {
        let rest = &chars[i..];
        let starts = |s: &str| s.chars().zip(rest).filter(|(a, b)| a == *b).count() == s.len();
        if starts("//") {
            while i < chars.len() && chars[i] != '\n' {
                i += 1;
            }
        } else if starts("/*") {
            let end = (i + 2..chars.len().saturating_sub(1)).find(|&j| chars[j] == '*' && chars[j + 1] == '/');
            let to = end.map_or(chars.len(), |j| j + 2);
            keep_lines(&mut out, i, to);
            i = to;
        } else if chars[i] == 'r'
            && (rest.get(1) == Some(&'"') || rest.get(1) == Some(&'#'))
            && !ident_before(&chars, i)
        {
            let hashes = rest[1..].iter().take_while(|&&c| c == '#').count();
            let open = i + 1 + hashes;
            if chars.get(open) != Some(&'"') {
                out.push(chars[i]);
                i += 1;
                continue;
            }
            let closes = |j: usize| chars[j] == '"' && (1..=hashes).all(|h| chars.get(j + h) == Some(&'#'));
            let to = (open + 1..chars.len()).find(|&j| closes(j)).map_or(chars.len(), |j| j + 1 + hashes);
            out.push_str("\"\"");
            keep_lines(&mut out, i, to);
            i = to;
        } else if chars[i] == '"' {
            let mut j = i + 1;
            while j < chars.len() && chars[j] != '"' {
                j += if chars[j] == '\\' { 2 } else { 1 };
            }
            out.push_str("\"\"");
            keep_lines(&mut out, i, j + 1);
            i = j + 1;
        } else if chars[i] == '\'' && rest.get(1) == Some(&'\\') {
            // From the escape's second character on: `'\''` closes at its third quote.
            let to = (i + 3..chars.len()).find(|&j| chars[j] == '\'').map_or(chars.len(), |j| j + 1);
            out.push_str("' '");
            i = to;
        } else if chars[i] == '\'' && rest.get(2) == Some(&'\'') {
            out.push_str("' '");
            i += 3;
        } else {
            out.push(chars[i]);
            i += 1;
        }
    }
    out
}

fn ident_before(chars: &[char], i: usize) -> bool {
    i > 0 && (chars[i - 1].is_alphanumeric() || chars[i - 1] == '_')
}

/// The index of the `}` that closes the `{` at `open`.
fn closing(code: &[u8], open: usize) -> usize {
    let mut depth = 0usize;
    for (j, &b) in code.iter().enumerate().skip(open) {
        match b {
            b'{' => depth += 1,
            b'}' => {
                depth -= 1;
                if depth == 0 {
                    return j;
                }
            }
            _ => {}
        }
    }
    code.len()
}

/// `code` (from [`code_only`]) with each `#[cfg(test)] mod … { … }` blanked, line for line.
fn without_unit_tests(code: &str) -> String {
    let mut code = code.to_owned();
    while let Some(at) = code.find("#[cfg(test)]") {
        let after = at + "#[cfg(test)]".len();
        let is_mod = code[after..].trim_start().starts_with("mod ");
        let end = match code[after..].find('{') {
            Some(open) if is_mod => closing(code.as_bytes(), after + open) + 1,
            _ => after,
        };
        let blank: String = code[at..end].chars().map(|c| if c == '\n' { '\n' } else { ' ' }).collect();
        code.replace_range(at..end, &blank);
    }
    code
}

/// Each function in `code`: its name, first line (from 1) and length in lines.
fn functions(code: &str) -> Vec<(String, usize, usize)> {
    let bytes = code.as_bytes();
    let line_of = |at: usize| code[..at].matches('\n').count() + 1;
    let mut out = Vec::new();
    let mut from = 0;
    while let Some(k) = code[from..].find("fn ") {
        let at = from + k;
        from = at + 3;
        if at > 0 && (bytes[at - 1].is_ascii_alphanumeric() || bytes[at - 1] == b'_') {
            continue;
        }
        let name: String = code[at + 3..].chars().take_while(|c| c.is_alphanumeric() || *c == '_').collect();
        // A declaration (a trait's, an extern's) ends at `;` before any body.
        let body = code[at..].find(['{', ';']).filter(|&j| bytes[at + j] == b'{');
        if let (false, Some(open)) = (name.is_empty(), body) {
            let close = closing(bytes, at + open);
            out.push((name, line_of(at), line_of(close) - line_of(at) + 1));
        }
    }
    out
}

#[test]
fn the_code_blanking_keeps_lines_and_drops_strings_comments_and_char_braces() {
    let src = "fn a() { let s = \"{{\"; // }\n let c = '{'; let r = r#\"}\"#; /* {\n */ }\nfn b<'x>(s: &'x str) {}\n";
    let code = code_only(src);
    assert_eq!(code.lines().count(), src.lines().count());
    let found = functions(&code);
    assert_eq!(found, vec![("a".to_string(), 1, 3), ("b".to_string(), 4, 1)]);
    let tested = without_unit_tests("fn kept() {}\n#[cfg(test)]\nmod tests {\n fn gone() {\n }\n}\n");
    assert_eq!(functions(&tested), vec![("kept".to_string(), 1, 1)]);
}

#[test]
fn no_shipped_function_is_longer_than_80_lines() {
    let mut long = Vec::new();
    let files = shipped_sources();
    assert!(files.len() > 50, "found only {} sources", files.len());
    for file in &files {
        let text = std::fs::read_to_string(file).expect("read");
        for (name, line, lines) in functions(&without_unit_tests(&code_only(&text))) {
            if lines > FUNCTION_LINES_MAX {
                long.push(format!(
                    "{}:{line} {name}: {lines} lines",
                    file.strip_prefix(root()).unwrap_or(file).display()
                ));
            }
        }
    }
    assert!(long.is_empty(), "functions over {FUNCTION_LINES_MAX} lines:\n{}", long.join("\n"));
}

#[test]
fn no_subcommand_uses_another_and_nothing_compiles_twice() {
    let src = root().join("src");
    for module in SUBCOMMANDS {
        let files: Vec<PathBuf> = if src.join(module).is_dir() {
            rust_files(&src.join(module))
        } else {
            vec![src.join(format!("{module}.rs"))]
        };
        assert!(files[0].exists(), "{}: the subcommand's module is gone; update SUBCOMMANDS", files[0].display());
        for file in files {
            let code = code_only(&std::fs::read_to_string(&file).expect("read"));
            for other in SUBCOMMANDS.iter().filter(|&&o| o != module) {
                assert!(
                    !code.contains(&format!("crate::{other}::")),
                    "{} uses the subcommand {other}: move what they share out of both",
                    file.display()
                );
            }
        }
    }
    for file in shipped_sources() {
        let code = code_only(&std::fs::read_to_string(&file).expect("read"));
        assert!(!code.contains("#[path"), "{}: a #[path] module compiles twice", file.display());
    }
}
