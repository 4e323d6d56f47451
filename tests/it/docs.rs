//! The documentation's links: every relative link and image in `README.md` and `docs/**/*.md`
//! names a file or folder that exists, and a `#anchor` names a heading of the Markdown file it
//! points into (GitHub's heading ids). Links inside code (fenced blocks, inline code spans) and
//! links with a scheme (`https:`, `mailto:`) are not checked.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// `README.md` and every `.md` file under `docs/`, sorted.
fn doc_files(root: &Path) -> Vec<PathBuf> {
    let mut out = crate::util::files_with_extension(&root.join("docs"), "md");
    let readme = root.join("README.md");
    if readme.is_file() {
        out.insert(0, readme);
    }
    out
}

/// `text` with every line of a fenced code block (``` or ~~~, fences included) blanked, so line
/// numbers stay.
fn without_fences(text: &str) -> String {
    let mut out = Vec::new();
    let mut fence: Option<&str> = None;
    for line in text.split('\n') {
        let t = line.trim_start();
        match fence {
            None if t.starts_with("```") || t.starts_with("~~~") => {
                fence = Some(&t[..3]);
                out.push("");
            }
            None => out.push(line),
            Some(f) => {
                if t.starts_with(f) {
                    fence = None;
                }
                out.push("");
            }
        }
    }
    out.join("\n")
}

/// `text` with every inline code span (a run of n backticks up to the next run of exactly n)
/// replaced by spaces, newlines kept. An unclosed run stays as it is.
fn without_code_spans(text: &str) -> String {
    let c: Vec<char> = text.chars().collect();
    let run_at = |i: usize| c[i..].iter().take_while(|&&x| x == '`').count();
    let mut out = String::with_capacity(text.len());
    let mut i = 0;
    while i < c.len() {
        if c[i] != '`' {
            out.push(c[i]);
            i += 1;
            continue;
        }
        let n = run_at(i);
        let mut j = i + n;
        let mut close = None;
        while j < c.len() {
            if c[j] == '`' {
                let m = run_at(j);
                if m == n {
                    close = Some(j + m);
                    break;
                }
                j += m;
            } else {
                j += 1;
            }
        }
        match close {
            Some(end) => {
                out.extend(c[i..end].iter().map(|&x| if x == '\n' { '\n' } else { ' ' }));
                i = end;
            }
            None => {
                out.extend(&c[i..i + n]);
                i += n;
            }
        }
    }
    out
}

/// GitHub's id for a heading: link targets dropped, lower case, everything but letters, digits,
/// spaces, `-` and `_` removed, spaces made `-`.
fn slug(heading: &str) -> String {
    let mut text = String::new();
    let mut rest = heading;
    // [text](target) → text
    while let Some(open) = rest.find('[') {
        match rest[open..].find("](").and_then(|m| rest[open + m..].find(')').map(|c| (open + m, open + m + c))) {
            Some((mid, close)) => {
                text.push_str(&rest[..open]);
                text.push_str(&rest[open + 1..mid]);
                rest = &rest[close + 1..];
            }
            None => break,
        }
    }
    text.push_str(rest);
    text.to_lowercase().chars().filter(|c| c.is_alphanumeric() || matches!(c, ' ' | '-' | '_')).map(|c| if c == ' ' { '-' } else { c }).collect()
}

/// The heading ids of a Markdown text, duplicates numbered as GitHub numbers them (`x`, `x-1`).
fn anchors(text: &str) -> Vec<String> {
    let mut seen: HashMap<String, usize> = HashMap::new();
    let mut out = Vec::new();
    for line in without_fences(text).lines() {
        let hashes = line.chars().take_while(|&c| c == '#').count();
        if !(1..=6).contains(&hashes) || !line[hashes..].starts_with(|c: char| c == ' ' || c == '\t') {
            continue;
        }
        let s = slug(line[hashes..].trim().trim_end_matches('#').trim());
        let k = seen.entry(s.clone()).or_insert(0);
        out.push(if *k == 0 { s.clone() } else { format!("{s}-{k}") });
        *k += 1;
    }
    out
}

/// Every link target of a Markdown text outside code, with its line: what follows each `](`.
fn link_targets(text: &str) -> Vec<(usize, String)> {
    let text = without_code_spans(&without_fences(text));
    let mut out = Vec::new();
    for (pos, _) in text.match_indices("](") {
        let rest = &text[pos + 2..];
        let target = match rest.strip_prefix('<') {
            Some(r) => r.split('>').next().unwrap_or(""),
            None => rest.split(|c: char| c.is_whitespace() || c == ')').next().unwrap_or(""),
        };
        out.push((text[..pos].matches('\n').count() + 1, target.to_string()));
    }
    out
}

/// A link with a scheme (`https:`, `mailto:`) or a protocol-relative one: not checked here.
fn is_external(target: &str) -> bool {
    target.starts_with("//")
        || target.split_once(':').is_some_and(|(scheme, _)| !scheme.is_empty() && scheme.chars().all(|c| c.is_ascii_alphanumeric() || matches!(c, '+' | '-' | '.')))
}

/// The broken relative links of `files` (paths relative to each file's folder), one message
/// each: `FILE:LINE: TARGET: why`.
fn broken_links(root: &Path, files: &[PathBuf]) -> Vec<String> {
    let mut headings: HashMap<PathBuf, Vec<String>> = HashMap::new();
    let mut broken = Vec::new();
    for file in files {
        let name = file.strip_prefix(root).unwrap_or(file).display().to_string();
        let text = match std::fs::read_to_string(file) {
            Ok(t) => t,
            Err(e) => {
                broken.push(format!("{name}: cannot be read: {e}"));
                continue;
            }
        };
        for (line, target) in link_targets(&text) {
            if target.is_empty() {
                broken.push(format!("{name}:{line}: an empty link target"));
                continue;
            }
            if is_external(&target) {
                continue;
            }
            let (path, anchor) = match target.split_once('#') {
                Some((p, a)) => (p, Some(a)),
                None => (target.as_str(), None),
            };
            let dest = if path.is_empty() { file.clone() } else { file.parent().unwrap_or(root).join(path) };
            if !dest.exists() {
                broken.push(format!("{name}:{line}: {target}: {} does not exist", dest.strip_prefix(root).unwrap_or(&dest).display()));
                continue;
            }
            let Some(anchor) = anchor.filter(|a| !a.is_empty()) else { continue };
            if !(dest.is_file() && dest.extension().is_some_and(|x| x == "md")) {
                continue;
            }
            let ids = headings.entry(dest.clone()).or_insert_with(|| std::fs::read_to_string(&dest).map(|t| anchors(&t)).unwrap_or_default());
            if !ids.iter().any(|id| id == anchor) {
                broken.push(format!("{name}:{line}: {target}: no heading #{anchor} in {}", dest.strip_prefix(root).unwrap_or(&dest).display()));
            }
        }
    }
    broken
}

#[test]
fn every_relative_link_and_image_in_the_docs_resolves() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let files = doc_files(root);
    assert!(files.len() >= 5, "README.md and docs/*.md not found under {}: {files:?}", root.display());
    let links: usize = files.iter().map(|f| std::fs::read_to_string(f).map(|t| link_targets(&t).len()).unwrap_or(0)).sum();
    assert!(links > 50, "only {links} links found in {} files: is the link scanner broken?", files.len());
    let broken = broken_links(root, &files);
    assert!(broken.is_empty(), "{} broken links in the docs:\n{}", broken.len(), broken.join("\n"));
}

#[test]
fn a_made_up_broken_link_is_reported() {
    let dir = std::env::temp_dir().join(format!("ovexp-docs-links-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(dir.join("sub")).unwrap();
    std::fs::write(dir.join("pic.png"), b"").unwrap();
    std::fs::write(dir.join("sub/b.md"), "# A Title: `with_code`\n\n## Twice\n\n## Twice\n\n[up](../a.md#links)\n").unwrap();
    let a = "# Links\n\n\
        [fine](sub/b.md) [anchor](sub/b.md#a-title-with_code) [second](sub/b.md#twice-1) ![img](pic.png) [self](#links)\n\
        [web](https://example.org/x.md) `[in code](gone.md)`\n\
        ```\n[in a fence](gone.md)\n```\n\
        [missing](nothere.md)\n\
        ![missing image](sub/none.png)\n\
        [bad anchor](sub/b.md#no-such-heading) [bad self](#nowhere)\n\
        [split\nacross lines](gone-too.md)\n";
    std::fs::write(dir.join("a.md"), a).unwrap();
    let files = vec![dir.join("a.md"), dir.join("sub/b.md")];
    let broken = broken_links(&dir, &files);
    std::fs::remove_dir_all(&dir).unwrap();
    let expect = ["a.md:8: nothere.md", "a.md:9: sub/none.png", "a.md:10: sub/b.md#no-such-heading", "a.md:10: #nowhere", "a.md:12: gone-too.md"];
    assert_eq!(broken.len(), expect.len(), "{broken:#?}");
    for (msg, want) in broken.iter().zip(expect) {
        assert!(msg.starts_with(want), "{msg:?} should start with {want:?} (all: {broken:#?})");
    }
}

#[test]
fn heading_ids_follow_github() {
    assert_eq!(slug("`ovexp-eval study`"), "ovexp-eval-study");
    assert_eq!(slug("Language maps (Eq. 1) and vision maps (Eq. 2)"), "language-maps-eq-1-and-vision-maps-eq-2");
    assert_eq!(slug("Where the target lies, and λ"), "where-the-target-lies-and-λ");
    assert_eq!(slug("See [the guide](GUIDE.md) now"), "see-the-guide-now");
    assert_eq!(anchors("# A\n```\n# not a heading\n```\n## A\n#nospace\n"), vec!["a", "a-1"]);
}
