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
    /// Its clock as the kernel reports it (`cpu MHz`; 0 where unknown). Lent machines with the
    /// same model name differ in clock and vector units, and timings with them.
    pub cpu_mhz: f64,
    /// The widest x86 vector extension the CPU has (`avx512f`, `avx2`, `sse4_2`, or `other`).
    pub simd: &'static str,
    /// Logical CPUs this process may use.
    pub logical_cpus: usize,
    /// `os-arch`, e.g. `linux-x86_64`.
    pub platform: String,
    /// This crate's version.
    pub version: &'static str,
    /// The git revision built from ([`deepsafempc::REVISION`]).
    pub revision: &'static str,
    /// Seconds since the Unix epoch when the record was taken (the end of the run).
    pub unix_time: u64,
}

/// Prints a measuring command's `--json`: `value` (an object) with the [`measured`] record
/// added under `"measured"`, pretty-printed (keys sorted, as every other JSON of the crate).
pub fn print_measured(mut value: serde_json::Value) -> anyhow::Result<()> {
    let Some(object) = value.as_object_mut() else {
        anyhow::bail!("a measurement's JSON must be an object");
    };
    object.insert("measured".into(), serde_json::to_value(measured())?);
    println!("{}", serde_json::to_string_pretty(&value)?);
    Ok(())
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
        cpu: cpu_field("model name").unwrap_or_else(|| "unknown".into()),
        cpu_mhz: cpu_field("cpu MHz")
            .and_then(|v| v.parse().ok())
            .unwrap_or(0.0),
        simd: simd(),
        logical_cpus: std::thread::available_parallelism().map_or(1, |n| n.get()),
        platform: format!("{}-{}", std::env::consts::OS, std::env::consts::ARCH),
        version: env!("CARGO_PKG_VERSION"),
        revision: deepsafempc::REVISION,
        unix_time: std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_secs()),
    }
}

/// The first value of `field` in `/proc/cpuinfo`.
fn cpu_field(field: &str) -> Option<String> {
    let text = std::fs::read_to_string("/proc/cpuinfo").ok()?;
    text.lines()
        .find(|l| l.starts_with(field))
        .and_then(|l| l.split_once(':'))
        .map(|(_, v)| v.trim().to_string())
}

fn simd() -> &'static str {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx512f") {
            return "avx512f";
        }
        if std::arch::is_x86_feature_detected!("avx2") {
            return "avx2";
        }
        if std::arch::is_x86_feature_detected!("sse4.2") {
            return "sse4_2";
        }
    }
    "other"
}
