//! Text that reaches the terminal: control characters from input files escaped, numbers
//! of many digits in scientific notation, long quotes capped, and stdout written without
//! panicking on a closed pipe.
//!
//! Rust prints `1e300_f64` as a 301-digit integer and `1e-300` with 300 zeros, and a
//! model or scenario `name` may hold NUL or ESC; every line the command prints goes
//! through [`sanitize`], so neither reaches the terminal raw, wherever it came from.

use std::io::Write;
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};

/// The most digits a number may print with before it is rewritten as `{:e}`: an `f64`
/// has at most 17 significant digits, so a longer run is the zeros of a huge or tiny
/// magnitude (`1e300` prints as 301 digits, `1e-300` with 300 zeros).
const MAX_DIGITS: usize = 21;

/// The most characters of one line of an error message; the rest is replaced by a count.
pub const MAX_ERROR_LINE_CHARS: usize = 400;

/// `text` with control characters (other than line feeds) escaped as `\u{…}` and every
/// run of more than 21 digits that parses as a number (and has no exponent yet) written in
/// scientific notation.
pub fn sanitize(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    let mut run = String::new();
    // `exponent`: the run is the mantissa of a number already in scientific notation.
    let flush = |run: &mut String, out: &mut String, exponent: bool| {
        let digits = run.chars().filter(char::is_ascii_digit).count();
        match run.parse::<f64>() {
            Ok(x) if digits > MAX_DIGITS && !exponent => out.push_str(&format!("{x:e}")),
            _ => out.push_str(run),
        }
        run.clear();
    };
    for c in text.chars() {
        if c.is_ascii_digit() || c == '.' {
            run.push(c);
            continue;
        }
        flush(&mut run, &mut out, c == 'e' || c == 'E');
        if c.is_control() && c != '\n' {
            out.push_str(&c.escape_unicode().to_string());
        } else {
            out.push(c);
        }
    }
    flush(&mut run, &mut out, false);
    out
}

/// [`sanitize`], then every line cut at [`MAX_ERROR_LINE_CHARS`] characters.
pub fn sanitize_error(text: &str) -> String {
    sanitize(text)
        .split('\n')
        .map(|line| {
            let count = line.chars().count();
            if count <= MAX_ERROR_LINE_CHARS {
                line.to_string()
            } else {
                let head: String = line.chars().take(MAX_ERROR_LINE_CHARS).collect();
                format!("{head}… ({} more characters)", count - MAX_ERROR_LINE_CHARS)
            }
        })
        .collect::<Vec<_>>()
        .join("\n")
}

/// A path for messages, in backquotes.
pub fn quoted_path(path: &Path) -> String {
    format!("`{}`", path.display())
}

/// Set by [`set_quiet`]: [`print_line`] writes nothing.
static QUIET: AtomicBool = AtomicBool::new(false);

/// Turns the lines the commands print on stdout off (`true`) or back on, for the whole
/// process. For library callers such as the Python bindings, whose results are the files
/// and return values: a line written to the process's stdout behind Python's `sys.stdout`
/// would interleave with its buffered output, and a closed stdout would end the process
/// ([`print_line`]). Errors are returned, never printed, either way.
pub fn set_quiet(quiet: bool) {
    QUIET.store(quiet, Ordering::Relaxed);
}

/// Writes one line to stdout (nothing after [`set_quiet`]`(true)`). A closed pipe (`flexbase … | head -1`) ends the process
/// quietly with exit code 0, as command-line tools do; any other write error with 1.
pub fn print_line(line: &str) {
    if QUIET.load(Ordering::Relaxed) {
        return;
    }
    let mut stdout = std::io::stdout().lock();
    let result = writeln!(stdout, "{}", sanitize(line)).and_then(|()| stdout.flush());
    if let Err(e) = result {
        if e.kind() == std::io::ErrorKind::BrokenPipe {
            std::process::exit(0);
        }
        // No stdout to report on: stderr, then the exit code.
        let _ = writeln!(std::io::stderr(), "flexbase: error: cannot write to stdout: {e}");
        std::process::exit(1);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn huge_and_tiny_numbers_print_in_scientific_notation() {
        assert_eq!(sanitize(&format!("got {}", 1e300)), "got 1e300");
        assert_eq!(sanitize(&format!("got {}", -1e-300)), "got -1e-300");
        assert_eq!(sanitize("got 0.5 and 12345"), "got 0.5 and 12345");
        assert_eq!(sanitize("50000001 steps"), "50000001 steps");
        // Already scientific (JSON from serde_json): untouched.
        let json = "1.2345678901234567e-14, 0.000012345678901234567e3";
        assert_eq!(sanitize(json), json);
    }

    #[test]
    fn control_characters_are_escaped() {
        assert_eq!(sanitize("a\u{1b}[31mb\u{0}c\nd"), "a\\u{1b}[31mb\\u{0}c\nd");
    }

    #[test]
    fn long_error_lines_are_cut() {
        let long = "x".repeat(1000);
        let cut = sanitize_error(&format!("{long}\nshort"));
        assert!(cut.starts_with(&"x".repeat(MAX_ERROR_LINE_CHARS)));
        assert!(cut.contains("… (600 more characters)\nshort"), "{cut}");
    }
}
