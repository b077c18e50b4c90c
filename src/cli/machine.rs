//! What a measurement ran on, recorded in the `--json` of the timing commands so that a table
//! rendered from that JSON can name its machine and command.

use serde::Serialize;

/// The machine and the command line of a measurement.
#[derive(Serialize, Debug, Clone)]
pub struct Measured {
    /// The command line as typed (program name reduced to `deepsafempc`).
    pub command: String,
    /// The CPU model (`model name` in `/proc/cpuinfo`; `unknown` elsewhere).
    pub cpu: String,
    /// Logical CPUs this process may use.
    pub logical_cpus: usize,
    /// `os-arch`, e.g. `linux-x86_64`.
    pub platform: String,
    /// This crate's version.
    pub version: &'static str,
    /// Seconds since the Unix epoch when the record was taken (the end of the run).
    pub unix_time: u64,
}

/// The record for this process, now.
pub fn measured() -> Measured {
    let mut args = std::env::args();
    let _program = args.next();
    let command = std::iter::once("deepsafempc".to_string())
        .chain(args)
        .collect::<Vec<_>>()
        .join(" ");
    Measured {
        command,
        cpu: cpu_model().unwrap_or_else(|| "unknown".into()),
        logical_cpus: std::thread::available_parallelism().map_or(1, |n| n.get()),
        platform: format!("{}-{}", std::env::consts::OS, std::env::consts::ARCH),
        version: env!("CARGO_PKG_VERSION"),
        unix_time: std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_secs()),
    }
}

fn cpu_model() -> Option<String> {
    let text = std::fs::read_to_string("/proc/cpuinfo").ok()?;
    text.lines()
        .find(|l| l.starts_with("model name"))
        .and_then(|l| l.split_once(':'))
        .map(|(_, v)| v.trim().to_string())
}
