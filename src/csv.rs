//! The crate's one CSV reader and writer: RFC 4180 (quoted cells, doubled quotes, CRLF), enough
//! for trajectories, stimulus lists, manifests and exports. Blank lines and lines starting with
//! `#` are skipped; a byte-order mark is dropped.

/// One record with the 1-based line it starts on.
#[derive(Clone, Debug, PartialEq)]
pub struct Record {
    pub line: usize,
    pub cells: Vec<String>,
}

/// Parses `text` into records; an unterminated quote is an error naming its line.
pub fn parse(text: &str) -> Result<Vec<Record>, (usize, String)> {
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let mut out = Vec::new();
    let mut chars = text.chars().peekable();
    let mut line = 1usize;
    loop {
        if chars.peek().is_none() {
            break;
        }
        let start = line;
        // Skip blank and comment lines.
        if matches!(chars.peek(), Some('\n') | Some('\r')) {
            if chars.next() == Some('\r') && chars.peek() == Some(&'\n') {
                chars.next();
            }
            line += 1;
            continue;
        }
        if chars.peek() == Some(&'#') {
            for c in chars.by_ref() {
                if c == '\n' {
                    break;
                }
            }
            line += 1;
            continue;
        }
        let mut cells = Vec::new();
        let mut cell = String::new();
        let mut quoted = false;
        let mut was_quoted = false;
        loop {
            match chars.next() {
                None => {
                    if quoted {
                        return Err((start, "a quoted cell is not closed".into()));
                    }
                    break;
                }
                Some('"') if quoted => {
                    if chars.peek() == Some(&'"') {
                        chars.next();
                        cell.push('"');
                    } else {
                        quoted = false;
                    }
                }
                Some('"') if cell.trim().is_empty() && !was_quoted => {
                    cell.clear();
                    quoted = true;
                    was_quoted = true;
                }
                Some(c) if quoted => {
                    if c == '\n' {
                        line += 1;
                    }
                    cell.push(c);
                }
                Some(',') => {
                    cells.push(finish(&cell, was_quoted));
                    cell.clear();
                    was_quoted = false;
                }
                Some('\r') if chars.peek() == Some(&'\n') => {}
                Some('\n') => {
                    line += 1;
                    break;
                }
                Some(c) => cell.push(c),
            }
        }
        cells.push(finish(&cell, was_quoted));
        out.push(Record { line: start, cells });
    }
    Ok(out)
}

fn finish(cell: &str, quoted: bool) -> String {
    if quoted {
        cell.to_string()
    } else {
        cell.trim().to_string()
    }
}

/// One CSV line (with `\n`), quoting cells that need it: those holding a separator, a quote or
/// a line break, with whitespace at either end (the reader trims unquoted cells), a first cell
/// that would read as a comment or a byte-order mark, and a lone empty cell (a blank line).
pub fn format_row<S: AsRef<str>>(cells: &[S]) -> String {
    let mut s = String::new();
    for (i, c) in cells.iter().enumerate() {
        if i > 0 {
            s.push(',');
        }
        let c = c.as_ref();
        let first =
            i == 0 && (c.starts_with(['#', '\u{feff}']) || (cells.len() == 1 && c.is_empty()));
        if c.contains([',', '"', '\n', '\r']) || c.trim() != c || first {
            s.push('"');
            s.push_str(&c.replace('"', "\"\""));
            s.push('"');
        } else {
            s.push_str(c);
        }
    }
    s.push('\n');
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_quotes_comments_and_line_numbers() {
        let t = "# a list\nid, script\n\n\"a,1\",\"say \"\"hi\"\"\"\r\nb,  x.ron  \n\"multi\nline\",y\n";
        let r = parse(t).unwrap();
        assert_eq!(r.len(), 4);
        assert_eq!(
            r[0],
            Record {
                line: 2,
                cells: vec!["id".into(), "script".into()]
            }
        );
        assert_eq!(r[1].cells, vec!["a,1", "say \"hi\""]);
        assert_eq!(r[1].line, 4);
        assert_eq!(r[2].cells, vec!["b", "x.ron"]);
        assert_eq!(r[3].cells, vec!["multi\nline", "y"]);
        assert_eq!(r[3].line, 6);
        assert!(parse("a,\"b\n").is_err());
    }

    #[test]
    fn writes_what_it_reads() {
        let cells = ["plain", "with,comma", "with \"quote\"", ""];
        let r = parse(&format_row(&cells)).unwrap();
        assert_eq!(r[0].cells, cells);
    }

    /// Records that used to write back as a comment, a blank line, a byte-order mark or trimmed
    /// text (the stimulus fuzz target writes every record it reads back).
    #[test]
    fn writes_back_records_that_read_as_something_else() {
        let rows: [&[&str]; 5] = [
            &["#not a comment", "x"],
            &[""],
            &["\ttab", "end\t"],
            &["\u{feff}mark"],
            &["a", "#fine"],
        ];
        for cells in rows {
            let text = format_row(cells);
            let r = parse(&text).unwrap();
            assert_eq!(r.len(), 1, "{text:?}");
            assert_eq!(r[0].cells, cells, "{text:?}");
        }
        assert_eq!(format_row(&["a", "#fine"]), "a,#fine\n");
    }
}
