//! Placeholder, removed once the first theorem-level test lands.
