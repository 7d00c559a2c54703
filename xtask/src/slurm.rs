//! `cargo xtask slurm` (part of `test`): a tiled bake of a bundled scene as a Slurm job
//! array on a one-node cluster started here from Debian's packages (`munged`,
//! `slurmctld`, `slurmd`, configured in a scratch folder, ports of their own), the way
//! `deploy/slurm/README.md` tells users to run it. A job solves the radiance cache,
//! four tasks that depend on it bake the shards, one of them fails (a folder stands where one of its tiles must go), is resubmitted and
//! resumes; a dependent job merges; every file must equal a one-process bake's, byte
//! for byte. A daemon that does not start is a failure with its log, never a skip.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};

/// The scratch folder, from the repository root.
const SCRATCH: &str = "target/irv/slurm";
/// Ports unlikely to be taken (the defaults are 6817 and 6818).
const CTLD_PORT: u16 = 16817;
const SLURMD_PORT: u16 = 16818;
const SHARDS: u32 = 4;

/// The daemons started, stopped however the test ends.
struct Cluster {
    dir: PathBuf,
    conf: PathBuf,
}

impl Cluster {
    fn command(&self, program: &str) -> Command {
        let mut c = Command::new(program);
        c.env("SLURM_CONF", &self.conf);
        c
    }

    fn output(&self, program: &str, args: &[&str]) -> Result<String> {
        let out = self
            .command(program)
            .args(args)
            .output()
            .with_context(|| format!("running {program}"))?;
        if !out.status.success() {
            bail!(
                "{program} {}: {}{}",
                args.join(" "),
                String::from_utf8_lossy(&out.stdout),
                String::from_utf8_lossy(&out.stderr)
            );
        }
        Ok(String::from_utf8_lossy(&out.stdout).into_owned())
    }

    fn log_tail(&self, name: &str) -> String {
        let text = std::fs::read_to_string(self.dir.join(name)).unwrap_or_default();
        let lines: Vec<&str> = text.lines().collect();
        lines[lines.len().saturating_sub(15)..].join("\n")
    }

    /// Submits `args` to sbatch; returns the job id.
    fn submit(&self, env: &[(&str, &str)], args: &[&str]) -> Result<String> {
        let mut c = self.command("sbatch");
        c.arg("--parsable").args(args).envs(env.iter().copied());
        let out = c.output().context("running sbatch")?;
        if !out.status.success() {
            bail!("sbatch: {}", String::from_utf8_lossy(&out.stderr));
        }
        let id = String::from_utf8_lossy(&out.stdout).trim().to_owned();
        Ok(id.split(';').next().unwrap_or_default().to_owned())
    }

    /// Waits until job `id` (all its array tasks) has left the queue; returns each
    /// task's (array index, state) as `scontrol` reports them.
    fn wait(&self, id: &str, limit: Duration) -> Result<Vec<(Option<u32>, String)>> {
        let start = Instant::now();
        while !self.output("squeue", &["-h", "-j", id])?.trim().is_empty() {
            if start.elapsed() > limit {
                bail!(
                    "job {id} still queued after {} s:\n{}",
                    limit.as_secs(),
                    self.log_tail("slurmctld.log")
                );
            }
            std::thread::sleep(Duration::from_millis(300));
        }
        let shown = self.output("scontrol", &["show", "job", id, "-o"])?;
        Ok(shown
            .lines()
            .map(|l| {
                let field = |k: &str| {
                    l.split_whitespace()
                        .find_map(|f| f.strip_prefix(k))
                        .map(str::to_owned)
                };
                (
                    field("ArrayTaskId=").and_then(|t| t.parse().ok()),
                    field("JobState=").unwrap_or_default(),
                )
            })
            .collect())
    }
}

impl Drop for Cluster {
    fn drop(&mut self) {
        let _ = self.command("scontrol").arg("shutdown").output();
        for pid_file in ["slurmd.pid", "slurmctld.pid", "munge/munged.pid"] {
            if let Ok(pid) = std::fs::read_to_string(self.dir.join(pid_file)) {
                let _ = Command::new("kill").arg(pid.trim()).output();
            }
        }
    }
}

fn binary(name: &str) -> bool {
    Command::new("sh")
        .args(["-c", &format!("command -v {name}")])
        .output()
        .is_ok_and(|o| o.status.success())
}

fn start(root: &Path) -> Result<Cluster> {
    for (program, package) in [
        ("munged", "munge"),
        ("slurmctld", "slurmctld"),
        ("slurmd", "slurmd"),
        ("sbatch", "slurm-client"),
    ] {
        crate::prereq::ensure_package(|| binary(program), package, "the Slurm test")?;
    }
    let dir = root.join(SCRATCH);
    let _ = std::fs::remove_dir_all(&dir);
    for sub in ["state", "spool", "munge", "logs"] {
        std::fs::create_dir_all(dir.join(sub))?;
    }
    // The short host name, which slurmd takes for its node's name.
    let host = std::fs::read_to_string("/proc/sys/kernel/hostname")
        .context("reading the host name")?
        .trim()
        .split('.')
        .next()
        .unwrap_or_default()
        .to_owned();
    let cpus = std::thread::available_parallelism().map_or(1, |n| n.get());
    let d = dir.display();
    let conf = dir.join("slurm.conf");
    std::fs::write(
        &conf,
        format!(
            "ClusterName=irv\nSlurmctldHost={host}\nSlurmUser=root\nSlurmdUser=root\n\
             AuthType=auth/munge\nAuthInfo=socket={d}/munge/munge.socket\nMpiDefault=none\n\
             ProctrackType=proctrack/linuxproc\nTaskPlugin=task/none\n\
             SelectType=select/cons_tres\nSelectTypeParameters=CR_Core\nReturnToService=2\n\
             JobAcctGatherType=jobacct_gather/none\nAccountingStorageType=accounting_storage/none\n\
             MailProg=/bin/true\nMinJobAge=600\n\
             StateSaveLocation={d}/state\nSlurmdSpoolDir={d}/spool\n\
             SlurmctldPidFile={d}/slurmctld.pid\nSlurmdPidFile={d}/slurmd.pid\n\
             SlurmctldLogFile={d}/slurmctld.log\nSlurmdLogFile={d}/slurmd.log\n\
             SlurmctldPort={CTLD_PORT}\nSlurmdPort={SLURMD_PORT}\n\
             NodeName={host} CPUs={cpus} State=UNKNOWN\n\
             PartitionName=irv Nodes=ALL Default=YES MaxTime=INFINITE State=UP\n"
        ),
    )?;
    // A key of this cluster's own, as munged wants it: the owner's alone.
    let key = dir.join("munge/munge.key");
    let mut bytes = [0u8; 1024];
    std::io::Read::read_exact(&mut std::fs::File::open("/dev/urandom")?, &mut bytes)?;
    std::fs::write(&key, bytes)?;
    crate::run(Command::new("chmod").args(["600", key.to_str().context("path")?]))?;
    let cluster = Cluster {
        dir: dir.clone(),
        conf,
    };
    let daemon = |c: &mut Command, what: &str, log: &str| -> Result<()> {
        let out = c.output().with_context(|| format!("starting {what}"))?;
        if !out.status.success() {
            bail!(
                "{what} did not start: {}{}\n{}",
                String::from_utf8_lossy(&out.stdout),
                String::from_utf8_lossy(&out.stderr),
                cluster.log_tail(log)
            );
        }
        Ok(())
    };
    daemon(
        Command::new("munged").args([
            "--force",
            &format!("--socket={d}/munge/munge.socket"),
            &format!("--pid-file={d}/munge/munged.pid"),
            &format!("--log-file={d}/munge/munged.log"),
            &format!("--seed-file={d}/munge/seed"),
            &format!("--key-file={}", key.display()),
        ]),
        "munged",
        "munge/munged.log",
    )?;
    daemon(
        cluster.command("slurmctld").arg("-i"),
        "slurmctld",
        "slurmctld.log",
    )?;
    daemon(&mut cluster.command("slurmd"), "slurmd", "slurmd.log")?;
    let start = Instant::now();
    loop {
        let state = cluster
            .output("sinfo", &["-h", "-o", "%t"])
            .unwrap_or_default();
        if state.trim() == "idle" {
            break;
        }
        if start.elapsed() > Duration::from_secs(30) {
            bail!(
                "the Slurm node is not idle after 30 s (sinfo: {}):\n{}\n{}",
                state.trim(),
                cluster.log_tail("slurmctld.log"),
                cluster.log_tail("slurmd.log")
            );
        }
        std::thread::sleep(Duration::from_millis(200));
    }
    eprintln!(
        "xtask: slurm: one-node cluster up in {:.1} s",
        start.elapsed().as_secs_f64()
    );
    Ok(cluster)
}

/// The files of `dir` but the logs, by name, with their bytes.
fn outputs(dir: &Path) -> Result<Vec<(String, Vec<u8>)>> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir)? {
        let p = e?.path();
        if p.is_file() && p.extension().is_some_and(|x| x == "irv" || x == "irvset") {
            out.push((
                p.file_name()
                    .context("name")?
                    .to_string_lossy()
                    .into_owned(),
                std::fs::read(&p)?,
            ));
        }
    }
    out.sort();
    Ok(out)
}

pub(crate) fn run(root: &Path) -> Result<()> {
    let started = Instant::now();
    crate::run(crate::cargo().args(["build", "--quiet", "--profile", "test", "-p", "irv"]))?;
    let irv = root.join("target/debug/irv");
    let cluster = start(root)?;
    let dir = cluster.dir.clone();
    // The open yard's own settings at fewer rays, without its noise target (at 64 rays
    // every probe is over it) and one level less deep (the tiles' agreement does not
    // need its finest level; CI's time does), in tiles of 8 m: 25 tiles.
    let scene = root.join("assets/scenes/open-yard.gltf");
    let yard = std::fs::read_to_string(root.join("assets/scenes/open-yard.toml"))?;
    let config = dir.join("yard-tiles.toml");
    let sky = root.join("assets/env/sky.hdr");
    let yard: String = yard
        .lines()
        .filter(|l| !l.starts_with("noise_target") && !l.starts_with("noisy_probe_rays"))
        .map(|l| format!("{l}\n"))
        .collect();
    let text = yard
        .replace("rays = 512", "rays = 64")
        .replace("spacing = 0.0625", "spacing = 0.125")
        .replace("max_level = 7", "max_level = 6")
        .replace(
            "\"../env/sky.hdr\"",
            &format!("{:?}", sky.display().to_string()),
        )
        + "\n[tiles]\nsize = 8.0\n";
    if !text.contains("rays = 64")
        || !text.contains("spacing = 0.125")
        || !text.contains("max_level = 6")
        || text.contains("../env/sky.hdr")
    {
        bail!(
            "the yard's config no longer says `rays = 512`, `spacing = 0.0625`, \
             `max_level = 7` and `map = \"../env/sky.hdr\"`"
        );
    }
    std::fs::write(&config, text)?;
    let result = (|| -> Result<()> {
        let (one, many) = (dir.join("one"), dir.join("many"));
        std::fs::create_dir_all(&one)?;
        std::fs::create_dir_all(&many)?;
        let s = scene.to_str().context("path")?;
        let c = config.to_str().context("path")?;
        let single = Command::new(&irv)
            .args([
                "bake",
                s,
                "--config",
                c,
                "-o",
                one.join("world.irvset").to_str().context("path")?,
                "--backend",
                "cpu",
                "--threads",
                "1",
                "--quiet",
            ])
            .output()?;
        if !single.status.success() {
            bail!(
                "the one-process bake: {}",
                String::from_utf8_lossy(&single.stderr)
            );
        }
        let reference = outputs(&one)?;
        // A folder where the last tile must go: the shard that owns it fails there.
        let last = reference
            .iter()
            .filter(|f| f.0.ends_with(".irv"))
            .map(|f| f.0.clone())
            .next_back()
            .context("no tiles")?;
        std::fs::create_dir_all(many.join(&last))?;
        let index = many.join("world.irvset");
        let index = index.to_str().context("path")?;
        let script = root.join("deploy/slurm/bake-array.sbatch");
        let script = script.to_str().context("path")?;
        let log = format!("{}/logs/%a.log", dir.display());
        let irv_env = irv.to_str().context("path")?;
        let env = [("IRV", irv_env), ("IRV_BACKEND", "cpu")];
        let prepare = root.join("deploy/slurm/prepare.sbatch");
        let plog = format!("{}/logs/prepare.log", dir.display());
        let prep = cluster.submit(
            &env,
            &["-o", &plog, prepare.to_str().context("path")?, s, c, index],
        )?;
        let array = format!("--array=0-{}", SHARDS - 1);
        let after = format!("--dependency=afterok:{prep}");
        let job = cluster.submit(&env, &[&after, &array, "-o", &log, script, s, c, index])?;
        let states = cluster.wait(&job, Duration::from_secs(600))?;
        let failed: Vec<u32> = states
            .iter()
            .filter(|(_, st)| st != "COMPLETED")
            .filter_map(|(t, _)| *t)
            .collect();
        if states.len() != SHARDS as usize || failed.len() != 1 {
            bail!("expected one failed task of {SHARDS}, scontrol says {states:?}");
        }
        for t in 0..SHARDS {
            let text = std::fs::read_to_string(dir.join(format!("logs/{t}.log")))?;
            if !text.contains("radiance cache: read from") {
                bail!("task {t} did not read the prepared cache:\n{text}");
            }
        }
        // The disk is fixed; the failed task runs again, keeping what it had written.
        std::fs::remove_dir(many.join(&last))?;
        let task = failed[0];
        let shards = SHARDS.to_string();
        let env = [
            ("IRV", irv_env),
            ("IRV_BACKEND", "cpu"),
            ("IRV_SHARDS", &shards),
        ];
        let again = format!("--array={task}");
        let log2 = format!("{}/logs/again-%a.log", dir.display());
        let job2 = cluster.submit(&env, &[&again, "-o", &log2, script, s, c, index])?;
        let states = cluster.wait(&job2, Duration::from_secs(600))?;
        if states.iter().any(|(_, st)| st != "COMPLETED") {
            bail!("the resubmitted task: {states:?}");
        }
        let resumed = std::fs::read_to_string(dir.join(format!("logs/again-{task}.log")))?;
        let (baked, kept) = (
            resumed.lines().filter(|l| l.contains(": baked ")).count(),
            resumed.lines().filter(|l| l.contains(": kept ")).count(),
        );
        if baked != 1 || kept == 0 {
            bail!("the resubmitted task baked {baked} tiles and kept {kept}:\n{resumed}");
        }
        let merge = root.join("deploy/slurm/merge.sbatch");
        let mlog = format!("{}/logs/merge.log", dir.display());
        let env = [("IRV", irv_env), ("IRV_BACKEND", "cpu")];
        let job3 = cluster.submit(
            &env,
            &[
                &format!("--dependency=afterok:{job2}"),
                "-o",
                &mlog,
                merge.to_str().context("path")?,
                s,
                c,
                index,
            ],
        )?;
        let states = cluster.wait(&job3, Duration::from_secs(300))?;
        if states.iter().any(|(_, st)| st != "COMPLETED") {
            bail!(
                "the merge job: {states:?}\n{}",
                std::fs::read_to_string(dir.join("logs/merge.log")).unwrap_or_default()
            );
        }
        let sharded = outputs(&many)?;
        let names = |v: &[(String, Vec<u8>)]| v.iter().map(|f| f.0.clone()).collect::<Vec<_>>();
        if names(&sharded) != names(&reference) {
            bail!(
                "the array wrote {:?}, one process {:?}",
                names(&sharded),
                names(&reference)
            );
        }
        for (a, b) in sharded.iter().zip(&reference) {
            if a.1 != b.1 {
                bail!("{} differs from the one-process bake's", a.0);
            }
        }
        eprintln!(
            "xtask: slurm: {SHARDS}-task array (one task failed, resubmitted, resumed with {kept} tiles kept) and merge wrote the one-process bake's {} files byte for byte, in {:.0} s",
            reference.len(),
            started.elapsed().as_secs_f64()
        );
        Ok(())
    })();
    drop(cluster);
    result
}
