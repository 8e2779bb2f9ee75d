//! Bad weights and inputs give clear errors, never panics (placeholder, filled below).
