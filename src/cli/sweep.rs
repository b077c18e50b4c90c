//! `sweep plan|run|job|emit|compare` and `report`.

use std::path::{Path, PathBuf};
use std::process::{Child, Command};
use std::time::Instant;

use anyhow::{Context, bail};
use clap::{Args, Subcommand};
use deepsafempc::sweep::emit::{K8sOptions, SlurmOptions, dockerfile, k8s_manifest, slurm_script};
use deepsafempc::sweep::{Job, RESULT_FILE, SweepSpec, compare_results, run_job};

use super::progress::Progress;

#[derive(Args, Debug)]
pub struct SweepArgs {
    #[command(subcommand)]
    pub command: SweepCommand,
}

#[derive(Subcommand, Debug)]
pub enum SweepCommand {
    /// List the jobs of a spec: index, folder (named by the job's hash) and state.
    Plan(PlanArgs),
    /// Run the unfinished jobs on this machine, N processes at a time.
    Run(RunArgs),
    /// Run job INDEX of a spec (what every runner calls; idempotent and resumable).
    Job(JobArgs),
    /// Write the Slurm array script, or the Kubernetes manifest and Dockerfile.
    Emit(EmitArgs),
    /// Compare two sweep outputs job by job (result.json byte for byte).
    Compare(CompareArgs),
}

#[derive(Args, Debug)]
pub struct PlanArgs {
    pub spec: PathBuf,
    /// Sweep output folder [default: out/sweeps/<name>].
    #[arg(long)]
    pub out: Option<PathBuf>,
    #[arg(long)]
    pub json: bool,
}

#[derive(Args, Debug)]
pub struct RunArgs {
    pub spec: PathBuf,
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Jobs at once.
    #[arg(long, default_value_t = 1, value_parser = super::count)]
    pub jobs: usize,
}

#[derive(Args, Debug)]
pub struct JobArgs {
    pub spec: PathBuf,
    /// The job's index in `sweep plan`.
    pub index: usize,
    #[arg(long)]
    pub out: Option<PathBuf>,
}

#[derive(Args, Debug)]
pub struct EmitArgs {
    pub spec: PathBuf,
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// An sbatch array script (`OUT/sweep.sbatch`).
    #[arg(long, conflicts_with = "k8s")]
    pub slurm: bool,
    /// A Kubernetes Indexed Job manifest and a Dockerfile (`OUT/sweep-job.yaml`, `OUT/Dockerfile`).
    #[arg(long)]
    pub k8s: bool,
    /// Slurm: array tasks at once.
    #[arg(long, default_value_t = 16, value_parser = super::count)]
    pub throttle: usize,
    /// Slurm: CPUs per task; Kubernetes: CPU request.
    #[arg(long, default_value_t = 2, value_parser = super::count)]
    pub cpus: usize,
    /// Slurm: time limit per task.
    #[arg(long, default_value = "04:00:00")]
    pub time: String,
    #[arg(long)]
    pub partition: Option<String>,
    /// Kubernetes: the image with the release binary.
    #[arg(long, default_value = "deepsafempc:latest")]
    pub image: String,
    /// Kubernetes: pods at once.
    #[arg(long, default_value_t = 8, value_parser = super::count)]
    pub parallelism: usize,
}

#[derive(Args, Debug)]
pub struct CompareArgs {
    pub a: PathBuf,
    pub b: PathBuf,
}

#[derive(Args, Debug)]
pub struct ReportArgs {
    /// Sweep outputs, job folders, or folders above them.
    #[arg(required = true)]
    pub dirs: Vec<PathBuf>,
    /// Where report.md, report.json and the curves go [default: the first folder].
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// The per-episode cost limit evaluation episodes are counted against and the figures draw
    /// (the Safety-Gymnasium velocity tasks' 25 unless told).
    #[arg(long, default_value_t = deepsafempc::sweep::report::DEFAULT_COST_LIMIT, value_parser = super::non_negative)]
    pub cost_limit: f64,
}

fn load(spec: &Path) -> anyhow::Result<(SweepSpec, Vec<Job>)> {
    let text =
        std::fs::read_to_string(spec).with_context(|| format!("reading {}", spec.display()))?;
    let s = SweepSpec::from_json(&text).with_context(|| spec.display().to_string())?;
    let jobs = s.plan()?;
    Ok((s, jobs))
}

fn out_dir(spec: &SweepSpec, out: &Option<PathBuf>) -> PathBuf {
    out.clone()
        .unwrap_or_else(|| PathBuf::from("out/sweeps").join(&spec.name))
}

fn job_dir(out: &Path, job: &Job) -> PathBuf {
    out.join("jobs").join(job.folder())
}

pub fn run(args: SweepArgs) -> anyhow::Result<()> {
    match args.command {
        SweepCommand::Plan(a) => plan(a),
        SweepCommand::Run(a) => run_local(a),
        SweepCommand::Job(a) => job(a),
        SweepCommand::Emit(a) => emit(a),
        SweepCommand::Compare(a) => {
            let diff = compare_results(&a.a, &a.b)?;
            if diff.is_empty() {
                println!("identical: every job's result.json is equal");
                Ok(())
            } else {
                for d in &diff {
                    println!("{d}");
                }
                bail!("{} job(s) differ", diff.len())
            }
        }
    }
}

/// `done` (its result holds this job's evaluations), `evaluations changed` (a result of
/// other evaluations, or a shielded job's snapshots without their filtered evaluations: `sweep
/// run` keeps the training and runs what is missing), `started` or `pending`.
fn state(dir: &Path, job: &deepsafempc::sweep::Job) -> &'static str {
    let result = std::fs::read_to_string(dir.join(RESULT_FILE))
        .ok()
        .and_then(|t| serde_json::from_str::<deepsafempc::sweep::JobResult>(&t).ok());
    if let Some(r) = result {
        if r.is_complete_for(job) {
            "done"
        } else {
            "evaluations changed"
        }
    } else if dir.join("train").is_dir() {
        "started"
    } else {
        "pending"
    }
}

fn plan(a: PlanArgs) -> anyhow::Result<()> {
    let (spec, jobs) = load(&a.spec)?;
    let out = out_dir(&spec, &a.out);
    if a.json {
        let rows: Vec<serde_json::Value> = jobs
            .iter()
            .enumerate()
            .map(|(i, j)| serde_json::json!({"index": i, "folder": j.folder(), "state": state(&job_dir(&out, j), j), "job": j}))
            .collect();
        println!("{}", serde_json::to_string_pretty(&rows)?);
        return Ok(());
    }
    println!("{}: {} jobs -> {}", spec.name, jobs.len(), out.display());
    println!("| index | task | method | seed | steps | backend | evaluations | state | folder |");
    println!("|---|---|---|---|---|---|---|---|---|");
    for (i, j) in jobs.iter().enumerate() {
        let evals: Vec<String> = j.evals.iter().map(|e| e.label()).collect();
        println!(
            "| {i} | {} | {} | {} | {} | {} | {} | {} | {} |",
            j.task,
            j.method.label(),
            j.seed,
            j.steps,
            j.backend,
            evals.join(", "),
            state(&job_dir(&out, j), j),
            j.folder()
        );
    }
    Ok(())
}

fn job(a: JobArgs) -> anyhow::Result<()> {
    let (spec, jobs) = load(&a.spec)?;
    let Some(job) = jobs.get(a.index) else {
        bail!(
            "{} has {} jobs; index {} is out of range",
            a.spec.display(),
            jobs.len(),
            a.index
        );
    };
    let dir = job_dir(&out_dir(&spec, &a.out), job);
    let start = Instant::now();
    let mut last = Instant::now();
    let outcome = run_job(job, &dir, &mut |msg| {
        // One line per phase and at most one every 10 s within a phase (the logs stay short).
        if !msg.starts_with("training:") || last.elapsed().as_secs() >= 10 {
            eprintln!(
                "[{:>6.0} s] {}: {msg}",
                start.elapsed().as_secs_f64(),
                job.folder()
            );
            last = Instant::now();
        }
    })?;
    println!(
        "{} {:?} in {:.1} s",
        dir.display(),
        outcome,
        start.elapsed().as_secs_f64()
    );
    Ok(())
}

/// A process pool over `sweep job`: finished jobs are skipped without starting a process.
fn run_local(a: RunArgs) -> anyhow::Result<()> {
    let (spec, jobs) = load(&a.spec)?;
    let out = out_dir(&spec, &a.out);
    let logs = out.join("logs");
    std::fs::create_dir_all(&logs)?;
    let exe = std::env::current_exe()?;
    let todo: Vec<usize> = (0..jobs.len())
        .filter(|&i| state(&job_dir(&out, &jobs[i]), &jobs[i]) != "done")
        .collect();
    let bar = Progress::new(jobs.len() as u64, "jobs", false);
    let mut done = jobs.len() - todo.len();
    bar.update(done as u64, &format!("{done} already done"));
    let threads = (std::thread::available_parallelism().map_or(2, |n| n.get()) / a.jobs).max(1);
    let mut running: Vec<(usize, Child)> = Vec::new();
    let mut queue = todo.into_iter();
    let mut failed = Vec::new();
    loop {
        while running.len() < a.jobs {
            let Some(i) = queue.next() else { break };
            let log = std::fs::File::create(logs.join(format!("{}.log", jobs[i].folder())))?;
            let child = Command::new(&exe)
                .args(["sweep", "job"])
                .arg(&a.spec)
                .arg(i.to_string())
                .arg("--out")
                .arg(&out)
                .env("RAYON_NUM_THREADS", threads.to_string())
                .stdout(log.try_clone()?)
                .stderr(log)
                .spawn()?;
            running.push((i, child));
        }
        if running.is_empty() {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(50));
        let mut k = 0;
        while k < running.len() {
            if let Some(status) = running[k].1.try_wait()? {
                let (i, _) = running.remove(k);
                if !status.success() {
                    failed.push(jobs[i].folder());
                }
                done += 1;
                bar.update(
                    done as u64,
                    &format!("{} running, {} failed", running.len(), failed.len()),
                );
            } else {
                k += 1;
            }
        }
    }
    bar.finish();
    if !failed.is_empty() {
        bail!(
            "{} job(s) failed (logs in {}): {}",
            failed.len(),
            logs.display(),
            failed.join(", ")
        );
    }
    println!(
        "{}: {} jobs done -> {}",
        spec.name,
        jobs.len(),
        out.display()
    );
    Ok(())
}

fn emit(a: EmitArgs) -> anyhow::Result<()> {
    let (spec, jobs) = load(&a.spec)?;
    let out = std::path::absolute(out_dir(&spec, &a.out))?;
    std::fs::create_dir_all(out.join("logs"))?;
    if a.slurm {
        let o = SlurmOptions {
            throttle: a.throttle,
            cpus_per_task: a.cpus,
            time_limit: a.time.clone(),
            partition: a.partition.clone(),
        };
        let exe = std::env::current_exe()?;
        let script = slurm_script(
            &spec.name,
            jobs.len(),
            &exe,
            &std::path::absolute(&a.spec)?,
            &out,
            &o,
        );
        let path = out.join("sweep.sbatch");
        std::fs::write(&path, script)?;
        println!("{}", path.display());
    } else if a.k8s {
        let o = K8sOptions {
            image: a.image.clone(),
            parallelism: a.parallelism,
            cpu: a.cpus.to_string(),
            ..K8sOptions::default()
        };
        let manifest = out.join("sweep-job.yaml");
        std::fs::write(&manifest, k8s_manifest(&spec.name, jobs.len(), &o))?;
        let docker = out.join("Dockerfile");
        std::fs::write(&docker, dockerfile())?;
        println!("{}\n{}", manifest.display(), docker.display());
    } else {
        bail!("say --slurm or --k8s");
    }
    Ok(())
}

pub fn report(a: ReportArgs) -> anyhow::Result<()> {
    let start = Instant::now();
    let results = deepsafempc::sweep::report::find_results(&a.dirs)?;
    if results.is_empty() {
        bail!("no finished job (result.json) under {:?}", a.dirs);
    }
    let dir = a.out.clone().unwrap_or_else(|| a.dirs[0].clone());
    let path = deepsafempc::sweep::report::write_report(&results, &dir, a.cost_limit)?;
    eprintln!(
        "{} runs in {:.2} s",
        results.len(),
        start.elapsed().as_secs_f64()
    );
    println!("{}", path.display());
    Ok(())
}
