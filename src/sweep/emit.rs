//! Scripts for existing schedulers. Every one runs `deepsafempc sweep job SPEC INDEX --out OUT`
//! for its index, so each runner fills the result tree the same way, and a requeued or
//! restarted index resumes where it stopped.

use std::path::Path;

/// Settings of the Slurm array.
#[derive(Debug, Clone)]
pub struct SlurmOptions {
    /// At most this many array tasks at once (`%N`).
    pub throttle: usize,
    /// CPUs per array task (`--cpus-per-task`, also `RAYON_NUM_THREADS`; default 2).
    pub cpus_per_task: usize,
    /// `HH:MM:SS` per task.
    pub time_limit: String,
    /// Slurm partition (`--partition`); `None` uses the cluster's default.
    pub partition: Option<String>,
}

impl Default for SlurmOptions {
    fn default() -> Self {
        Self {
            throttle: 16,
            cpus_per_task: 2,
            time_limit: "04:00:00".into(),
            partition: None,
        }
    }
}

fn quote(p: &Path) -> String {
    format!("'{}'", p.display().to_string().replace('\'', "'\\''"))
}

/// An `sbatch` array script: one index per job, a throttle, per-job logs in `OUT/logs`, and
/// `--requeue`, so that a preempted task starts again and resumes from its checkpoint.
pub fn slurm_script(
    name: &str,
    jobs: usize,
    binary: &Path,
    spec: &Path,
    out: &Path,
    o: &SlurmOptions,
) -> String {
    let partition = o
        .partition
        .as_ref()
        .map_or(String::new(), |p| format!("#SBATCH --partition={p}\n"));
    format!(
        "#!/bin/bash\n\
         # deepsafempc sweep '{name}': {jobs} jobs. Submit with `sbatch` (add --wait to block).\n\
         #SBATCH --job-name=dsm-{name}\n\
         #SBATCH --array=0-{last}%{throttle}\n\
         #SBATCH --cpus-per-task={cpus}\n\
         #SBATCH --time={time}\n\
         {partition}\
         #SBATCH --output={out}/logs/slurm-%A_%a.out\n\
         #SBATCH --open-mode=append\n\
         #SBATCH --requeue\n\
         # A preempted or requeued task runs again: `sweep job` skips what is done and resumes\n\
         # the training from its last checkpoint.\n\
         set -euo pipefail\n\
         export RAYON_NUM_THREADS=\"${{SLURM_CPUS_PER_TASK:-{cpus}}}\"\n\
         exec {bin} sweep job {spec} \"$SLURM_ARRAY_TASK_ID\" --out {outq}\n",
        last = jobs.saturating_sub(1),
        throttle = o.throttle.max(1),
        cpus = o.cpus_per_task.max(1),
        time = o.time_limit,
        out = out.display(),
        outq = quote(out),
        bin = quote(binary),
        spec = quote(spec),
    )
}

/// Settings of the Kubernetes Indexed Job.
#[derive(Debug, Clone)]
pub struct K8sOptions {
    /// Container image with the `deepsafempc` binary (default `deepsafempc:latest`).
    pub image: String,
    /// Pods running at once (capped at the number of jobs; default 8).
    pub parallelism: usize,
    /// CPU request per pod, as Kubernetes writes it (also `RAYON_NUM_THREADS`; default `"2"`).
    pub cpu: String,
    /// Memory request and limit per pod, e.g. `4Gi` (the default).
    pub memory: String,
    /// A PersistentVolumeClaim the results land on (mounted at /results).
    pub results_claim: String,
    /// A ConfigMap holding the spec as `sweep.json` (mounted at /spec).
    pub spec_config_map: String,
}

impl Default for K8sOptions {
    fn default() -> Self {
        Self {
            image: "deepsafempc:latest".into(),
            parallelism: 8,
            cpu: "2".into(),
            memory: "4Gi".into(),
            results_claim: "deepsafempc-results".into(),
            spec_config_map: "deepsafempc-sweep".into(),
        }
    }
}

/// A `batch/v1` Indexed Job: one completion index per sweep job; a failed pod is retried per
/// index (`backoffLimitPerIndex`) and resumes from the checkpoint on the shared volume.
pub fn k8s_manifest(name: &str, jobs: usize, o: &K8sOptions) -> String {
    // A DNS label: lowercase letters, digits and '-', at most 63 characters, alphanumeric ends
    // (Indexed Jobs add "-<index>-<suffix>" to pod names, so the name is kept to 40).
    let mut k8s_name: String = format!("dsm-{name}")
        .to_lowercase()
        .chars()
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '-' })
        .take(40)
        .collect();
    while k8s_name.ends_with('-') {
        k8s_name.pop();
    }
    format!(
        "# deepsafempc sweep '{name}': {jobs} jobs as one Indexed Job.\n\
         # kubectl create configmap {cm} --from-file=sweep.json=SPEC; kubectl apply -f THIS\n\
         apiVersion: batch/v1\n\
         kind: Job\n\
         metadata:\n\
         \x20 name: {k8s_name}\n\
         \x20 labels:\n\
         \x20   app: deepsafempc\n\
         spec:\n\
         \x20 completionMode: Indexed\n\
         \x20 completions: {jobs}\n\
         \x20 parallelism: {par}\n\
         \x20 backoffLimitPerIndex: 3\n\
         \x20 maxFailedIndexes: {jobs}\n\
         \x20 template:\n\
         \x20   metadata:\n\
         \x20     labels:\n\
         \x20       app: deepsafempc\n\
         \x20   spec:\n\
         \x20     restartPolicy: Never\n\
         \x20     containers:\n\
         \x20       - name: sweep-job\n\
         \x20         image: {image}\n\
         \x20         command: [\"sh\", \"-c\", \"exec deepsafempc sweep job /spec/sweep.json \\\"$JOB_COMPLETION_INDEX\\\" --out /results\"]\n\
         \x20         env:\n\
         \x20           - name: RAYON_NUM_THREADS\n\
         \x20             value: \"{cpu}\"\n\
         \x20         resources:\n\
         \x20           requests:\n\
         \x20             cpu: \"{cpu}\"\n\
         \x20             memory: {mem}\n\
         \x20           limits:\n\
         \x20             memory: {mem}\n\
         \x20         volumeMounts:\n\
         \x20           - name: results\n\
         \x20             mountPath: /results\n\
         \x20           - name: spec\n\
         \x20             mountPath: /spec\n\
         \x20             readOnly: true\n\
         \x20     volumes:\n\
         \x20       - name: results\n\
         \x20         persistentVolumeClaim:\n\
         \x20           claimName: {claim}\n\
         \x20       - name: spec\n\
         \x20         configMap:\n\
         \x20           name: {cm}\n",
        par = o.parallelism.max(1).min(jobs.max(1)),
        image = o.image,
        cpu = o.cpu,
        mem = o.memory,
        claim = o.results_claim,
        cm = o.spec_config_map,
    )
}

/// A two-stage Dockerfile for the release binary (built with no system libraries; the shipped
/// policies and reference data stay at the path the binary was built with).
pub fn dockerfile() -> String {
    "# deepsafempc release binary for sweeps, built from the repository root:\n\
     #   docker build -t deepsafempc:latest -f OUT/Dockerfile .\n\
     # (a .dockerignore with `target` and `out` keeps the build context small)\n\
     FROM rust:1.95-bookworm AS build\n\
     WORKDIR /opt/deepsafempc\n\
     COPY . .\n\
     RUN cargo build --release --locked\n\
     \n\
     FROM debian:bookworm-slim\n\
     WORKDIR /opt/deepsafempc\n\
     # The binary reads shipped policies and reference data under the path it was built in.\n\
     COPY --from=build /opt/deepsafempc/assets /opt/deepsafempc/assets\n\
     COPY --from=build /opt/deepsafempc/target/release/deepsafempc /usr/local/bin/deepsafempc\n\
     ENTRYPOINT [\"deepsafempc\"]\n"
        .into()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_scripts_run_every_index_through_sweep_job() {
        let s = slurm_script(
            "t",
            4,
            Path::new("/b/dsm"),
            Path::new("/s/spec.json"),
            Path::new("/o"),
            &SlurmOptions::default(),
        );
        assert!(s.contains("#SBATCH --array=0-3%16"));
        assert!(s.contains("#SBATCH --requeue"));
        assert!(s.contains(
            "exec '/b/dsm' sweep job '/s/spec.json' \"$SLURM_ARRAY_TASK_ID\" --out '/o'"
        ));
        let k = k8s_manifest("t", 4, &K8sOptions::default());
        assert!(k.contains("completionMode: Indexed") && k.contains("completions: 4"));
        assert!(k.contains("parallelism: 4"));
        assert!(dockerfile().contains("cargo build --release --locked"));
        let long = k8s_manifest(
            "A_very_long_sweep_name_with_CAPITALS_and_more_text_",
            1,
            &K8sOptions::default(),
        );
        let name = long
            .lines()
            .find_map(|l| l.strip_prefix("  name: "))
            .unwrap();
        assert!(name.len() <= 40 && !name.ends_with('-'), "{name}");
        assert!(
            name.chars()
                .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '-')
        );
    }
}
