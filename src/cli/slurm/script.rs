//! The sbatch scripts of a run's job arrays, and submitting them.

use std::path::Path;
use std::process::Command;

/// `0-3,5`: an --array list.
pub(super) fn ranges(ix: &[usize]) -> String {
    let mut out: Vec<String> = Vec::new();
    let mut i = 0;
    while i < ix.len() {
        let mut j = i;
        while j + 1 < ix.len() && ix[j + 1] == ix[j] + 1 {
            j += 1;
        }
        out.push(if j > i {
            format!("{}-{}", ix[i], ix[j])
        } else {
            ix[i].to_string()
        });
        i = j + 1;
    }
    out.join(",")
}

pub(super) fn sh_quote(s: &str) -> String {
    format!("'{}'", s.replace('\'', r"'\''"))
}

/// What one job array's script says.
pub(super) struct Script<'a> {
    /// The job's name (`fgmcal-<run>-<name>`) and where its logs and exit codes go.
    pub job_name: String,
    pub name: &'a str,
    /// Directory of `logs/` and `status/`.
    pub dir: &'a Path,
    pub elements: &'a [usize],
    pub max_parallel: Option<usize>,
    /// `#SBATCH` options: partition, account, time, mem, cpus-per-task …
    pub options: Vec<(&'static str, String)>,
    /// The command each element runs (`$SLURM_ARRAY_TASK_ID` in it).
    pub command: String,
    pub comment: String,
}

impl Script<'_> {
    pub fn text(&self) -> String {
        let d = self.dir.display().to_string();
        let name = self.name;
        let mut s = String::from("#!/bin/bash\n");
        s.push_str(&format!("#SBATCH --job-name={}\n", self.job_name));
        let throttle = self.max_parallel.map_or(String::new(), |n| format!("%{n}"));
        s.push_str(&format!(
            "#SBATCH --array={}{throttle}\n",
            ranges(self.elements)
        ));
        s.push_str(&format!("#SBATCH --output={d}/logs/{name}-%a-%A.log\n"));
        s.push_str("#SBATCH --kill-on-invalid-dep=yes\n");
        s.push_str("#SBATCH --requeue\n");
        for (k, v) in &self.options {
            s.push_str(&format!("#SBATCH --{k}={v}\n"));
        }
        s.push_str(&format!("# {}\n", self.comment));
        s.push_str("set -u\n");
        s.push_str(&format!(
            "rc_file={}/status/{name}-\"$SLURM_ARRAY_TASK_ID\".rc\n",
            sh_quote(&d)
        ));
        s.push_str("mkdir -p \"$(dirname \"$rc_file\")\"\nrm -f \"$rc_file\"\n");
        s.push_str("trap 'echo \"fgmcal: the task got SIGTERM (scancel, time limit or preemption)\" >&2' TERM\n");
        s.push_str(&format!("{}\nrc=$?\n", self.command));
        // The exit code beside the log, through a temporary name the fold sweeps.
        s.push_str("tmp=\"$(dirname \"$rc_file\")/.$(basename \"$rc_file\").$$.tmp\"\n");
        s.push_str("echo \"$rc\" > \"$tmp\" && mv -f \"$tmp\" \"$rc_file\"\nexit \"$rc\"\n");
        s
    }
}

/// `sbatch --parsable [--dependency=afterok:…] SCRIPT`: the job id.
pub(super) fn sbatch(path: &Path, after: &[String]) -> Result<String, String> {
    let mut c = Command::new("sbatch");
    c.arg("--parsable");
    if !after.is_empty() {
        c.arg(format!("--dependency=afterok:{}", after.join(":")));
    }
    c.arg(path);
    let o = c
        .output()
        .map_err(|e| format!("cannot run sbatch: {e} (is the Slurm client installed?)"))?;
    if !o.status.success() {
        return Err(format!(
            "sbatch {}: {}",
            path.display(),
            String::from_utf8_lossy(&o.stderr).trim()
        ));
    }
    let out = String::from_utf8_lossy(&o.stdout);
    Ok(out.trim().split(';').next().unwrap_or("").to_string())
}
