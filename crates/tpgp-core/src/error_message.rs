//! One line for an error and its causes.
//!
//! The error types of this crate follow the Rust convention: a variant that wraps another
//! error returns it as `source()` and does not repeat its message in its own, so printing
//! only `to_string()` drops the cause. [`error_message`] joins the whole chain, each message
//! once (it also skips a cause whose text an outer message already quotes, as errors of
//! other crates may).

use std::error::Error;

/// `outer: cause: root cause`, each message said once.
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
    msg
}
