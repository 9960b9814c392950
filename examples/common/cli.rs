//! What the command-line programs share beyond the library: their exit
//! codes and their handling of a closed pipe. `four_uav` and `campaign`
//! include this file with `#[path]`, as does the distributed `fleet`.
// Each program uses only some of these items.
#![allow(dead_code)]

/// The exit code of a program whose run stopped mid-way
/// ([`ccmpc::experiment::ExperimentError::Stopped`]) and whose partial
/// outputs were written.
pub const EXIT_STOPPED: u8 = 2;

/// The exit code of a program that wrote nothing: a bad argument, scenario
/// or output folder, a run that could not start, or outputs that could not
/// be written.
pub const EXIT_ERROR: u8 = 1;

/// `Ok(())` for a write that failed because the reader went away (a closed
/// pipe: `four_uav | head -1`), so that the program ends quietly; any other
/// result unchanged.
///
/// # Errors
/// `result`'s error, unless it is [`std::io::ErrorKind::BrokenPipe`].
pub fn quiet_broken_pipe(result: std::io::Result<()>) -> std::io::Result<()> {
    match result {
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(()),
        other => other,
    }
}
