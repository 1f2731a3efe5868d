//! One line for an error and its causes.
//!
//! Some error types of this workspace quote their cause in their own message, others (the
//! Rust convention, e.g. [`crate::file::FileError`]) leave it to `source()`: printing only
//! `to_string()` can drop the cause, printing every message of the chain can say it twice.
//! [`error_message`] joins the chain, skipping a cause an outer message already quotes.

use std::error::Error;

/// Longest word (a run without white space: a path, a name, a topic) an error line repeats
/// whole; longer ones keep their start and end (a hostile 100 000-character frame name
/// would otherwise fill the terminal).
pub const MAX_WORD: usize = 200;

/// `outer: cause: root cause`, each message said once, words over [`MAX_WORD`] characters
/// shortened ([`shorten_words`]).
///
/// ```
/// use tpgp_core::error_message;
/// use tpgp_core::model::Model;
///
/// let e = Model::load(std::path::Path::new("/no/such/model.json")).unwrap_err();
/// let text = error_message(&e);
/// assert!(text.starts_with("/no/such/model.json: "), "{text}");
/// assert_eq!(text.matches("os error").count(), 1, "{text}");
/// ```
pub fn error_message(err: &(dyn Error + 'static)) -> String {
    let mut msg = String::new();
    let mut current = Some(err);
    while let Some(e) = current {
        let text = e.to_string();
        if !text.is_empty() && !msg.contains(&text) {
            if !msg.is_empty() {
                msg.push_str(": ");
            }
            msg.push_str(&text);
        }
        current = e.source();
    }
    shorten_words(&msg, MAX_WORD)
}

/// `text` with every word longer than `max` characters cut to its first and last characters
/// around `...(N characters)...`; white space and shorter words unchanged.
pub fn shorten_words(text: &str, max: usize) -> String {
    let mut out = String::with_capacity(text.len().min(4 * max));
    let mut word = String::new();
    let flush = |word: &mut String, out: &mut String| {
        let n = word.chars().count();
        if n > max {
            let head: String = word.chars().take(max * 2 / 3).collect();
            let tail: String = word.chars().skip(n - max / 6).collect();
            out.push_str(&format!("{head}...({n} characters)...{tail}"));
        } else {
            out.push_str(word);
        }
        word.clear();
    };
    for c in text.chars() {
        if c.is_whitespace() {
            flush(&mut word, &mut out);
            out.push(c);
        } else {
            word.push(c);
        }
    }
    flush(&mut word, &mut out);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, thiserror::Error)]
    #[error("outer")]
    struct Outer(#[source] std::io::Error);

    #[derive(Debug, thiserror::Error)]
    #[error("quoting: {0}")]
    struct Quoting(#[source] std::io::Error);

    #[test]
    fn each_cause_once() {
        let io = || std::io::Error::other("disk on fire");
        assert_eq!(error_message(&Outer(io())), "outer: disk on fire");
        assert_eq!(error_message(&Quoting(io())), "quoting: disk on fire");
    }

    #[test]
    fn long_words_are_shortened() {
        let name = "n".repeat(100_000);
        let short = shorten_words(&format!("frame '{name}' unknown"), 200);
        assert!(short.len() < 300, "{}", short.len());
        assert!(short.starts_with("frame 'nnn") && short.ends_with("nnn' unknown"), "{short}");
        assert!(short.contains("(100002 characters)"), "{short}");
        // Multi-byte characters are cut at character boundaries; short text is unchanged.
        assert!(shorten_words(&"é".repeat(500), 200).contains("(500 characters)"));
        assert_eq!(shorten_words("a  b\tc", 200), "a  b\tc");
    }
}
