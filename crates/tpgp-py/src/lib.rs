//! Python bindings for tpgp (skeleton; see issue 5).
