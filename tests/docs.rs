//! docs/cli.md documents every command and every option of `ctp`, and
//! nothing else: each command of `ctp --help` has a section `## ctp
//! COMMAND`, each option of `ctp COMMAND --help` heads a row there as
//! `` `--option` `` or `` `--option VALUE` ``, and every `--option` the
//! section names exists. The README stays a guide of at most 350 lines
//! and links every page of docs/.

mod common;
use common::ctp;

fn read(path: &str) -> String {
    std::fs::read_to_string(format!("{}/{path}", env!("CARGO_MANIFEST_DIR")))
        .unwrap_or_else(|e| panic!("{path}: {e}"))
}

/// The commands listed by `ctp --help` (without `help`).
fn commands() -> Vec<String> {
    let o = ctp(&["--help"]);
    assert_eq!(o.status.code(), Some(0));
    let help = String::from_utf8(o.stdout).unwrap();
    let list = &help[help.find("Commands:").expect("a command list")..];
    list.lines()
        .skip(1)
        .take_while(|l| l.starts_with("  "))
        .filter_map(|l| l.split_whitespace().next())
        .filter(|c| *c != "help")
        .map(String::from)
        .collect()
}

/// The `--long` options in a text (`--help` excluded), in order, once each.
fn long_options(text: &str) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    for (i, _) in text.match_indices("--") {
        let name: String = text[i + 2..]
            .chars()
            .take_while(|c| c.is_ascii_alphanumeric() || *c == '-')
            .collect();
        let before = text[..i].chars().last();
        let starts_a_word = name.starts_with(|c: char| c.is_ascii_lowercase());
        if !starts_a_word || matches!(before, Some(c) if c.is_ascii_alphanumeric() || c == '-') {
            continue;
        }
        if name != "help" && name != "version" && !out.contains(&name) {
            out.push(name);
        }
    }
    out
}

/// The section `## ctp COMMAND` of docs/cli.md, up to the next `## `.
fn section<'a>(doc: &'a str, command: &str) -> Option<&'a str> {
    let head = format!("\n## ctp {command}\n");
    let start = doc.find(&head)? + head.len();
    let end = doc[start..].find("\n## ").map_or(doc.len(), |e| start + e);
    Some(&doc[start..end])
}

#[test]
fn cli_page_documents_every_command_and_option_and_no_other() {
    let doc = read("docs/cli.md");
    let cmds = commands();
    assert!(cmds.len() >= 7, "commands from --help: {cmds:?}");
    let mut problems = Vec::new();
    for c in &cmds {
        let Some(sec) = section(&doc, c) else {
            problems.push(format!("no section `## ctp {c}`"));
            continue;
        };
        let o = ctp(&[c, "--help"]);
        assert_eq!(o.status.code(), Some(0), "ctp {c} --help");
        let help = long_options(&String::from_utf8(o.stdout).unwrap());
        for opt in &help {
            if !sec.contains(&format!("`--{opt}`")) && !sec.contains(&format!("`--{opt} ")) {
                problems.push(format!("ctp {c}: `--{opt}` is not in its table"));
            }
        }
        for opt in long_options(sec) {
            if !help.contains(&opt) {
                problems.push(format!(
                    "ctp {c}: the page names --{opt}, which `ctp {c} --help` lacks"
                ));
            }
        }
    }
    assert!(problems.is_empty(), "docs/cli.md:\n{}", problems.join("\n"));
}

#[test]
fn readme_is_a_guide_that_links_every_page() {
    let readme = read("README.md");
    let lines = readme.lines().count();
    assert!(lines <= 350, "README.md has {lines} lines");
    let dir = format!("{}/docs", env!("CARGO_MANIFEST_DIR"));
    for e in std::fs::read_dir(dir).unwrap() {
        let name = e.unwrap().file_name().into_string().unwrap();
        if name.ends_with(".md") {
            assert!(
                readme.contains(&format!("(docs/{name})")),
                "README.md does not link docs/{name}"
            );
        }
    }
}
