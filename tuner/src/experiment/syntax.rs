//! An experiment file's TOML syntax, and the parser's messages quoted within bounds.

use std::path::Path;

use super::InputError;

/// Parses TOML text; the error names the file, line and column.
pub fn parse_toml(text: &str, path: &Path) -> Result<toml::Table, InputError> {
    // a file with control characters is no TOML text at all (a binary, the environment of a
    // process): named by where, never quoted
    if let Some((i, line)) = text
        .lines()
        .enumerate()
        .find(|(_, l)| l.chars().any(|c| c.is_control() && c != '\t' && c != '\r'))
    {
        let col = line
            .chars()
            .position(|c| c.is_control() && c != '\t' && c != '\r')
            .unwrap_or(0);
        return Err(InputError::Syntax {
            path: path.to_owned(),
            message: format!(
                "line {}, column {}: a control character: this is not a TOML text file",
                i + 1,
                col + 1
            ),
        });
    }
    text.parse()
        .map_err(|e: toml::de::Error| InputError::Syntax {
            path: path.to_owned(),
            message: excerpt(e.to_string().trim()),
        })
}

/// A parser's message as a bounded excerpt: at most 12 lines of at most 120 characters, with
/// control characters escaped, so a file that is not TOML at all (a binary, the process's
/// environment) is quoted, not printed.
fn excerpt(message: &str) -> String {
    const LINES: usize = 12;
    const WIDTH: usize = 100;
    let mut out: Vec<String> = message
        .lines()
        .take(LINES)
        .map(|l| {
            let mut s: String = l
                .chars()
                .take(WIDTH)
                .flat_map(|c| match c.is_control() && c != '\t' {
                    true => c.escape_default().collect::<Vec<_>>(),
                    false => vec![c],
                })
                .collect();
            if l.chars().count() > WIDTH {
                s.push('…');
            }
            s
        })
        .collect();
    if message.lines().count() > LINES {
        out.push("…".into());
    }
    out.join("\n")
}
