//! CLI commands (placeholder).
