//! Text for messages: values from files or processes cut to a readable length, numbers in a
//! short form whatever their magnitude, and words quoted for a POSIX shell.

use std::fmt;

/// The longest excerpt of a value that a message quotes, in characters.
pub const EXCERPT_CHARS: usize = 80;

/// `word` as one word of a POSIX shell command line: as it is when it holds only letters,
/// digits and `_ @ % + = : , . / -`, else in single quotes (a quote inside as `'\''`).
///
/// ```
/// use mmnarx::text::shell_word;
/// assert_eq!(shell_word("data/run_1.csv"), "data/run_1.csv");
/// assert_eq!(shell_word("y,u in@1"), "'y,u in@1'");
/// assert_eq!(shell_word("it's"), "'it'\\''s'");
/// assert_eq!(shell_word(""), "''");
/// ```
pub fn shell_word(word: &str) -> String {
    let plain = |c: char| c.is_ascii_alphanumeric() || "_@%+=:,./-".contains(c);
    if !word.is_empty() && word.chars().all(plain) {
        word.to_owned()
    } else {
        format!("'{}'", word.replace('\'', "'\\''"))
    }
}

/// `text` cut to [`EXCERPT_CHARS`] characters, with `…` when something was cut, and control
/// characters escaped (`\n`, `\u{7f}`), so that the message stays one line.
///
/// ```
/// use mmnarx::text::excerpt;
/// assert_eq!(excerpt("abc"), "abc");
/// let long = "x".repeat(1000);
/// assert_eq!(excerpt(&long).chars().count(), 81);
/// assert!(excerpt(&long).ends_with('…'));
/// assert_eq!(excerpt("a\nb"), "a\\nb");
/// ```
pub fn excerpt(text: &str) -> String {
    let mut out = String::new();
    for c in text.chars().take(EXCERPT_CHARS) {
        if c.is_control() {
            out.extend(c.escape_default());
        } else {
            out.push(c);
        }
    }
    if text.chars().nth(EXCERPT_CHARS).is_some() {
        out.push('…');
    }
    out
}

/// A number for a message: Rust's shortest round-trip `{}` form for magnitudes in
/// [1e-4, 1e6) and zero, the `{:e}` form (`1e300`, `-2.5e-9`) otherwise, so that no value
/// prints as hundreds of digits; `inf`, `-inf` and `NaN` as they are.
///
/// ```
/// use mmnarx::text::Short;
/// assert_eq!(Short(0.25).to_string(), "0.25");
/// assert_eq!(Short(1e300).to_string(), "1e300");
/// assert_eq!(Short(-2.5e-9).to_string(), "-2.5e-9");
/// assert_eq!(Short(f64::INFINITY).to_string(), "inf");
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Short(pub f64);

impl fmt::Display for Short {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let v = self.0;
        let magnitude = v.abs();
        if v == 0.0 || !v.is_finite() || (1e-4..1e6).contains(&magnitude) {
            write!(f, "{v}")
        } else {
            write!(f, "{v:e}")
        }
    }
}
