//! `deepsafempc`: the command-line front end.

mod cli;

use clap::Parser;

fn main() -> anyhow::Result<()> {
    // Rust ignores SIGPIPE, so printing into a closed pipe (`| head`) panics; a command-line
    // tool should end quietly instead, as with the default action.
    #[cfg(unix)]
    // SAFETY: called once at start-up, before any thread exists; SIG_DFL is a valid action.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    let args = cli::Cli::parse();
    cli::run(args)
}
