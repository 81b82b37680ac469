//! The command line's help as a user reads it: a one-line summary per command in the list, and
//! no source-code markup (rustdoc links) in any command's help.

use std::process::Command;

fn help(args: &[&str]) -> String {
    let o = Command::new(env!("CARGO_BIN_EXE_talkinghead"))
        .args(args)
        .env("COLUMNS", "100")
        .output()
        .expect("run talkinghead");
    assert!(o.status.success(), "talkinghead {args:?} failed");
    String::from_utf8(o.stdout).expect("UTF-8 help")
}

/// The commands listed by `talkinghead --help`, each with its summary's lines.
fn commands() -> Vec<(String, Vec<String>)> {
    let text = help(&["--help"]);
    let list = text
        .split("Commands:\n")
        .nth(1)
        .and_then(|rest| rest.split("\n\n").next())
        .expect("a Commands: section");
    let mut out: Vec<(String, Vec<String>)> = Vec::new();
    for line in list.lines() {
        let body = line.trim_start();
        let indent = line.len() - body.len();
        match out.last_mut() {
            Some((_, lines)) if indent > 2 => lines.push(body.to_string()),
            _ => {
                let (name, summary) = body.split_once(' ').unwrap_or((body, ""));
                out.push((name.to_string(), vec![summary.trim().to_string()]));
            }
        }
    }
    out
}

#[test]
fn every_command_has_a_one_line_summary() {
    let commands = commands();
    assert!(commands.len() > 10, "too few commands parsed: {commands:?}");
    for (name, lines) in &commands {
        assert_eq!(
            lines.len(),
            1,
            "`{name}`'s summary in `talkinghead --help` wraps over {} lines: {lines:?}",
            lines.len()
        );
        assert!(!lines[0].is_empty(), "`{name}` has no summary");
    }
}

#[test]
fn no_help_shows_source_markup() {
    for (name, _) in commands().iter().filter(|(n, _)| n != "help") {
        for flag in ["-h", "--help"] {
            let text = help(&[name, flag]);
            assert!(
                !text.contains("[`"),
                "`talkinghead {name} {flag}` shows a rustdoc link: {}",
                text.lines().find(|l| l.contains("[`")).unwrap_or_default()
            );
        }
    }
}
