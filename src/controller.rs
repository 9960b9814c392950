//! The per-step CCMPC controller: equations (7)–(17) assembled into one solve.
