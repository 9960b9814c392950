//! Where the binaries of this crate are looked for.

use std::path::{Path, PathBuf};

use crate::Error;

/// Where [`binary_beside_exe`] looks for the binary `name` of this crate
/// (`agent`, `fleet`; the platform's executable suffix is added) for the
/// executable `exe`, in order: the folder of `exe`; then, if that folder is
/// named `examples` or `deps` (an example or a test built by Cargo), the
/// folder above it (`target/<profile>/`, where Cargo puts the binaries).
/// Empty when `exe` has no parent (a root or an empty path); a bare file
/// name's folder is the empty path, so its candidate is `name` relative to
/// the current folder (the running executable's path, from
/// [`std::env::current_exe`], is absolute).
#[must_use]
pub fn binary_candidates(exe: &Path, name: &str) -> Vec<PathBuf> {
    let file = format!("{name}{}", std::env::consts::EXE_SUFFIX);
    let Some(folder) = exe.parent() else {
        return Vec::new();
    };
    let mut candidates = vec![folder.join(&file)];
    if folder
        .file_name()
        .is_some_and(|f| f == "examples" || f == "deps")
    {
        if let Some(above) = folder.parent() {
            candidates.push(above.join(&file));
        }
    }
    candidates
}

/// The binary `name` of this crate (`agent`, `fleet`) built beside the
/// running executable: the first of [`binary_candidates`] of
/// [`std::env::current_exe`] that is a file.
///
/// # Errors
/// [`Error::MissingBinary`], naming the binary and the folders looked in,
/// if none is; [`Error::Other`] if the running executable's path is not
/// known.
pub fn binary_beside_exe(name: &str) -> Result<PathBuf, Error> {
    let exe = std::env::current_exe()
        .map_err(|e| Error::Other(format!("the path of this executable: {e}")))?;
    let candidates = binary_candidates(&exe, name);
    if let Some(found) = candidates.iter().find(|c| c.is_file()) {
        return Ok(found.clone());
    }
    Err(Error::MissingBinary {
        name: format!("{name}{}", std::env::consts::EXE_SUFFIX),
        looked_in: candidates
            .iter()
            .filter_map(|c| c.parent().map(Path::to_path_buf))
            .collect(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A binary is looked for beside the executable, and above an
    /// `examples/` or `deps/` folder; missing, the error names it and the
    /// folders looked in.
    #[test]
    fn binaries_are_looked_for_beside_the_executable_and_above_examples() {
        let exe = |name: &str| format!("{name}{}", std::env::consts::EXE_SUFFIX);
        let target = Path::new("/work/target/debug");
        assert_eq!(
            binary_candidates(&target.join(exe("fleet")), "agent"),
            [target.join(exe("agent"))]
        );
        for folder in ["examples", "deps"] {
            let built = target.join(folder).join(exe("network_effects-0123abcd"));
            assert_eq!(
                binary_candidates(&built, "fleet"),
                [
                    target.join(folder).join(exe("fleet")),
                    target.join(exe("fleet"))
                ]
            );
        }
        // An `examples` folder is one named so, not one whose name ends so.
        let other = Path::new("/work/my-examples").join(exe("x"));
        assert_eq!(
            binary_candidates(&other, "fleet"),
            [Path::new("/work/my-examples").join(exe("fleet"))]
        );
        assert!(binary_candidates(Path::new("/"), "fleet").is_empty());
        let missing = "no-such-binary-of-ccmpc-distributed";
        let message = binary_beside_exe(missing).unwrap_err().to_string();
        let looked_in: Vec<String> = binary_candidates(&std::env::current_exe().unwrap(), missing)
            .iter()
            .map(|c| c.parent().unwrap().display().to_string())
            .collect();
        // This test's binary is in `target/<profile>/deps/`: two folders.
        assert_eq!(looked_in.len(), 2, "{looked_in:?}");
        assert!(
            message.starts_with(&format!(
                "the `{}` binary is in none of the folders looked in ({}): build",
                exe(missing),
                looked_in.join(", ")
            )),
            "{message}"
        );
    }
}
