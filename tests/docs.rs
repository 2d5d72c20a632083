//! The documentation holds: every relative link and `#anchor` in README.md,
//! ARCHITECTURE.md, CHANGELOG.md, BENCHMARKS.md and docs/ resolves, and the
//! README's five-minute tour runs as written, block by block, each block
//! followed by a `text` block printing exactly that (as rustdoc runs a doc
//! example). The tour runs live DDS in its own ROS_DOMAIN_ID, confined to
//! loopback.

mod common;

use common::{figure, root, venv_python, Proc, Ros};
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

/// The markdown files a reader walks through.
fn documents() -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> =
        ["README.md", "ARCHITECTURE.md", "CHANGELOG.md", "BENCHMARKS.md"].iter().map(|f| root().join(f)).collect();
    v.extend(common::files_with_extension("docs", "md"));
    v
}

/// Markdown text with fenced code blocks and inline code spans blanked out,
/// line for line, so that neither their links nor their `#` lines count.
fn prose(text: &str) -> Vec<String> {
    let mut in_fence = false;
    text.lines()
        .map(|line| {
            if line.trim_start().starts_with("```") {
                in_fence = !in_fence;
                return String::new();
            }
            if in_fence {
                return String::new();
            }
            // Inline code: drop what lies between pairs of backticks.
            let mut out = String::new();
            let mut in_code = false;
            for c in line.chars() {
                if c == '`' {
                    in_code = !in_code;
                } else if !in_code {
                    out.push(c);
                }
            }
            out
        })
        .collect()
}

/// GitHub's anchor of a heading: lower case, punctuation dropped (letters,
/// digits, `-`, `_` and spaces kept), spaces as `-`; a repeated anchor gets
/// `-1`, `-2`, ...
fn anchors(text: &str) -> BTreeSet<String> {
    let mut seen: BTreeMap<String, usize> = BTreeMap::new();
    let mut out = BTreeSet::new();
    let mut in_fence = false;
    for line in text.lines() {
        if line.trim_start().starts_with("```") {
            in_fence = !in_fence;
            continue;
        }
        if in_fence || !line.starts_with('#') {
            continue;
        }
        let title = line.trim_start_matches('#');
        if !title.starts_with(' ') {
            continue;
        }
        let slug: String = title
            .trim()
            .to_lowercase()
            .chars()
            .filter(|c| c.is_alphanumeric() || *c == '-' || *c == '_' || *c == ' ')
            .map(|c| if c == ' ' { '-' } else { c })
            .collect();
        let n = seen.entry(slug.clone()).or_insert(0);
        out.insert(if *n == 0 { slug.clone() } else { format!("{slug}-{n}") });
        *n += 1;
    }
    out
}

/// Every `](target)` of a document's prose, with its line number.
fn links(text: &str) -> Vec<(usize, String)> {
    let mut out = Vec::new();
    for (i, line) in prose(text).iter().enumerate() {
        let mut rest = line.as_str();
        while let Some(at) = rest.find("](") {
            let after = &rest[at + 2..];
            let Some(end) = after.find(')') else { break };
            out.push((i + 1, after[..end].to_string()));
            rest = &after[end..];
        }
    }
    out
}

#[test]
fn every_relative_link_and_anchor_in_the_docs_resolves() {
    let mut broken = Vec::new();
    let mut checked = 0;
    for doc in documents() {
        let text = std::fs::read_to_string(&doc).expect("read");
        for (line, target) in links(&text) {
            if target.starts_with("http://") || target.starts_with("https://") || target.starts_with("mailto:") {
                continue;
            }
            checked += 1;
            let (path, anchor) = match target.split_once('#') {
                Some((p, a)) => (p, Some(a)),
                None => (target.as_str(), None),
            };
            let file: PathBuf = if path.is_empty() { doc.clone() } else { doc.parent().expect("dir").join(path) };
            let name = doc.strip_prefix(root()).unwrap_or(&doc).display().to_string();
            if !file.exists() {
                broken.push(format!("{name}:{line}: {target}: no such file"));
                continue;
            }
            if let Some(anchor) = anchor {
                let is_markdown = file.extension().and_then(|e| e.to_str()) == Some("md");
                let target_text = std::fs::read_to_string(&file).unwrap_or_default();
                if !is_markdown || !anchors(&target_text).contains(anchor) {
                    broken.push(format!("{name}:{line}: {target}: no heading with anchor #{anchor}"));
                }
            }
        }
    }
    assert!(checked > 50, "only {checked} links found: the parser lost them");
    assert!(broken.is_empty(), "broken links:\n{}", broken.join("\n"));
}

#[test]
fn anchors_follow_githubs_rules() {
    let text = "# The network: how much delay\n## Outputs of `convoy sim`\n## A\n## A\n```sh\n# not a heading\n```\n";
    let a = anchors(text);
    assert!(a.contains("the-network-how-much-delay"));
    assert!(a.contains("outputs-of-convoy-sim"));
    assert!(a.contains("a") && a.contains("a-1"));
    assert!(!a.contains("not-a-heading"));
}

/// A fenced block of the README's tour: its info string and its text.
#[derive(Debug)]
struct Block {
    lang: String,
    body: String,
}

/// The fenced blocks of the section headed `## {title}` of a markdown text.
fn section_blocks(text: &str, title: &str) -> Vec<Block> {
    let heading = format!("## {title}");
    let start = text.find(&heading).unwrap_or_else(|| panic!("no section {heading:?}"));
    let section = &text[start + heading.len()..];
    let section = &section[..section.find("\n## ").unwrap_or(section.len())];
    let mut blocks = Vec::new();
    let mut current: Option<Block> = None;
    for line in section.lines() {
        match (&mut current, line.strip_prefix("```")) {
            (None, Some(lang)) => current = Some(Block { lang: lang.trim().to_string(), body: String::new() }),
            (Some(_), Some(_)) => blocks.push(current.take().expect("open block")),
            (Some(b), None) => {
                b.body.push_str(line);
                b.body.push('\n');
            }
            (None, None) => {}
        }
    }
    blocks
}

/// Output against the text the README shows: line for line, where a line
/// `...` stands for any number of lines.
fn matches_shown(actual: &str, shown: &str) -> bool {
    fn go(a: &[&str], s: &[&str]) -> bool {
        match s.split_first() {
            None => a.is_empty(),
            Some((&"...", rest)) => (0..=a.len()).any(|k| go(&a[k..], rest)),
            Some((line, rest)) => a.first().is_some_and(|l| l.trim_end() == line.trim_end()) && go(&a[1..], rest),
        }
    }
    let a: Vec<&str> = actual.lines().collect();
    let s: Vec<&str> = shown.lines().collect();
    go(&a, &s)
}

#[test]
fn shown_output_matching_skips_with_an_ellipsis() {
    assert!(matches_shown("a\nb\nc\nd\n", "a\n...\nd\n"));
    assert!(matches_shown("a\nd\n", "a\n...\nd\n"));
    assert!(!matches_shown("a\nb\n", "a\n"));
    assert!(!matches_shown("a\nx\n", "a\n...\nd\n"));
}

/// A shell running the tour's blocks as a reader would in a terminal: in the
/// test's directory (with the repository's `launch_configs/`), with the
/// built `convoy` first on PATH and the exports of earlier blocks.
struct Terminal<'a> {
    ros: &'a Ros,
    exports: String,
    path: String,
}

impl Terminal<'_> {
    fn command(&self, program: &Path, args: &[&str]) -> Command {
        let mut cmd = Command::new(program);
        cmd.args(args).current_dir(self.ros.dir.path()).stdin(Stdio::null()).env("PATH", &self.path);
        // The test's own domain and loopback confinement, whatever the
        // README's blocks export.
        self.ros.env(&mut cmd);
        cmd
    }

    fn shell(&self, body: &str) -> Command {
        let script = format!("set -euo pipefail\n{}{body}", self.exports);
        self.command(Path::new("bash"), &["-c", &script])
    }
}

#[test]
fn the_readme_tour_runs_and_prints_what_it_says() {
    let _serial = common::serial();
    let readme = std::fs::read_to_string(root().join("README.md")).expect("README.md");
    let blocks = section_blocks(&readme, "A five-minute tour");
    assert!(blocks.len() >= 6, "the tour has {} blocks: {blocks:?}", blocks.len());

    let ros = Ros::new(72);
    std::os::unix::fs::symlink(root().join("launch_configs"), ros.path("launch_configs")).expect("symlink");
    let bin_dir = Path::new(env!("CARGO_BIN_EXE_convoy")).parent().expect("bin dir").to_path_buf();
    let mut term = Terminal {
        ros: &ros,
        exports: String::new(),
        path: format!("{}:{}", bin_dir.display(), std::env::var("PATH").unwrap_or_default()),
    };

    // The blocks in order. A launch runs in the background, as in a first
    // terminal; the blocks after it run beside it until the next shell
    // block, which waits for it to end.
    let mut background: Option<Proc> = None;
    let mut ran = 0;
    let mut i = 0;
    while i < blocks.len() {
        let block = &blocks[i];
        let shown = blocks.get(i + 1).filter(|b| b.lang == "text").map(|b| b.body.clone());
        let step = if shown.is_some() { 2 } else { 1 };
        match block.lang.as_str() {
            "sh" if block.body.trim_start().starts_with("export ") => {
                term.exports.push_str(&block.body);
            }
            "sh" if block.body.contains("convoy launch") => {
                let log = ros.path("tour-launch.log");
                let file = std::fs::File::create(&log).expect("log");
                let child = term
                    .shell(&block.body)
                    .stdout(file.try_clone().expect("dup"))
                    .stderr(file)
                    .spawn()
                    .expect("bash starts");
                background = Some(Proc { name: "tour launch".into(), child, log });
            }
            "sh" => {
                if let Some(mut launch) = background.take() {
                    let status = launch.wait_for(120.0).expect("the tour's launch ends");
                    assert!(status.success(), "the tour's launch failed:\n{}", launch.log_text());
                }
                let out = term.shell(&block.body).output().expect("bash runs");
                let stdout = String::from_utf8_lossy(&out.stdout);
                assert!(
                    out.status.success(),
                    "README block failed:\n{}\nstdout:\n{stdout}\nstderr:\n{}",
                    block.body,
                    String::from_utf8_lossy(&out.stderr)
                );
                if let Some(shown) = &shown {
                    assert!(
                        matches_shown(&stdout, shown),
                        "README block\n{}printed\n{stdout}\nnot\n{shown}",
                        block.body
                    );
                }
            }
            "python" => {
                let script = ros.write("convoy_inspect.py", &block.body);
                let python = venv_python("kilted");
                let out = term.command(&python, &[script.to_str().expect("utf8")]).output().expect("python runs");
                let stdout = String::from_utf8_lossy(&out.stdout);
                assert!(
                    out.status.success(),
                    "README's rclpy block failed:\nstdout:\n{stdout}\nstderr:\n{}",
                    String::from_utf8_lossy(&out.stderr)
                );
                let shown = shown.as_deref().expect("the rclpy block shows what it prints");
                assert!(matches_shown(&stdout, shown), "README's rclpy block printed\n{stdout}\nnot\n{shown}");
            }
            other => panic!("a tour block of kind {other:?}: the test runs sh and python"),
        }
        ran += 1;
        i += step;
    }
    if let Some(mut launch) = background.take() {
        let status = launch.wait_for(120.0).expect("the tour's launch ends");
        assert!(status.success(), "the tour's launch failed:\n{}", launch.log_text());
    }

    // What the prose after the blocks says they made.
    for made in [
        "out/sim/trajectory.csv",
        "out/live/metrics.json",
        "out/bag/metadata.yaml",
        "out/report/index.html",
        "out/sweep/sweep.csv",
        "out/sweep/index.html",
    ] {
        assert!(ros.path(made).exists(), "the tour did not make {made}");
    }
    let rows = std::fs::read_to_string(ros.path("out/sweep/sweep.csv")).expect("sweep.csv").lines().count();
    assert_eq!(rows, 1 + 3 * 2, "sweep.csv: a header and one row per point");
    // The live run settles as the offline one does (the README's claim that
    // launch and sim run the same file): R1's spacing RMS under 5 mm.
    let live: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(ros.path("out/live/metrics.json")).expect("metrics"))
            .expect("json");
    // The window after the file's 30 s of transient is not empty: R1's
    // steady circle was fitted in it.
    assert!(
        live["followers"][0]["steady_state_radius_m"].is_f64(),
        "the tour's live run has no metrics window: {live}"
    );
    let r1 = live["followers"][0]["spacing_error_rms_m"].as_f64().expect("R1's spacing RMS");
    figure("tour: live R1 spacing RMS (m)", r1, 0.005);
    assert!(r1 < 0.005, "the tour's live R1 spacing RMS {r1} m");
    assert!(ran >= 5, "ran {ran} blocks: export, sim, launch, rclpy, analysis");
}
