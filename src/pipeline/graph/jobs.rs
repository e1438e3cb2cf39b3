//! A plan's Slurm job arrays: one job per stage (the merge tasks of each stage in a
//! job of their own, which waits for that stage only), each array element running
//! a group of consecutive tasks so that no job has more than the site's
//! `MaxArraySize` elements; and each job's `--time` and `--mem` from the plan's cost
//! model (docs/cluster.md). Grouping changes which process runs a task, nothing
//! else: the tasks, their blocks and their files are the plan's.

use super::{Plan, Stage, Task, TaskKind};
use crate::pipeline::CostConfig;
use std::ops::Range;

/// What a site allows and a submission asks for.
#[derive(Clone, Copy, Debug)]
pub struct JobLimits {
    /// Most elements of one job array (`MaxArraySize` less one at most).
    pub max_array_size: usize,
    /// Threads of each task (`--cpus-per-task`).
    pub cpus_per_task: usize,
}

impl Default for JobLimits {
    fn default() -> Self {
        JobLimits {
            max_array_size: 1000,
            cpus_per_task: 1,
        }
    }
}

/// One job array.
#[derive(Clone, Debug, PartialEq)]
pub struct Job {
    /// `offsets`, …, `merge-offsets`, …, `reconcile`, `fold`.
    pub name: String,
    pub stage: Stage,
    /// The job's tasks: indices `first .. first + count` of `stage`.
    pub first: usize,
    pub count: usize,
    /// Tasks per array element.
    pub group: usize,
    /// Jobs it waits for (by name; all their tasks must succeed).
    pub after: Vec<String>,
    /// The cost model's estimate: CPU-seconds of the largest element, and the
    /// limits written into the script.
    pub cpu_s: f64,
    pub time_s: u64,
    pub mem_mib: u64,
}

impl Job {
    pub fn elements(&self) -> usize {
        self.count.div_ceil(self.group.max(1))
    }

    /// The tasks (indices in the stage) of array element `e`.
    pub fn tasks_of(&self, e: usize) -> Range<usize> {
        let a = self.first + e * self.group;
        a.min(self.first + self.count)..(a + self.group).min(self.first + self.count)
    }

    /// The array element that runs task `index` of the stage, if this job does.
    pub fn element_of(&self, stage: Stage, index: usize) -> Option<usize> {
        (stage == self.stage && index >= self.first && index < self.first + self.count)
            .then(|| (index - self.first) / self.group.max(1))
    }
}

/// Tasks of one array element a stage's processes share their threads over:
/// offsets and products run orbits and days in parallel, the others one thread.
fn parallel(stage: Stage) -> bool {
    matches!(stage, Stage::Offsets | Stage::Products)
}

/// `--time` of a job (`parallel`: its tasks spread over their threads): the largest element's estimated CPU-seconds on its threads,
/// times the margin, at least `min_time_s`, in whole minutes.
pub fn time_limit(c: &CostConfig, parallel: bool, cpu_s: f64, threads: usize) -> u64 {
    let eff = if parallel { threads.max(1) } else { 1 } as f64;
    let s = (c.margin * cpu_s / eff).max(c.min_time_s);
    ((s / 60.0).ceil() as u64).max(1) * 60
}

/// `--mem` of a job: the base, and on each thread the largest unit of its tasks
/// (a day, an orbit) at the measured bytes per vector, times the margin.
fn mem_limit(c: &CostConfig, tasks: &[&Task], threads: usize) -> u64 {
    let unit = tasks.iter().map(|t| t.cost.unit_vectors).max().unwrap_or(0);
    mem_for(c, unit, threads)
}

/// `--mem` of a task whose threads each hold `unit` vectors.
pub fn mem_for(c: &CostConfig, unit: u64, threads: usize) -> u64 {
    let unit = unit as f64;
    let mib = c.mem_base_mib + threads.max(1) as f64 * unit * c.mem_bytes_per_vector / 1048576.0;
    (c.mem_margin * mib).ceil() as u64
}

/// The jobs of `plan`, in submission order; stages without tasks have none.
pub fn jobs(plan: &Plan, limits: &JobLimits) -> Vec<Job> {
    let c = &plan.config.plan.cost;
    let mut v: Vec<Job> = Vec::new();
    let mut add = |name: String, stage: Stage, tasks: Vec<&Task>, after: Vec<String>| {
        let (Some(first), Some(last)) = (tasks.first(), tasks.last()) else {
            return;
        };
        let count = last.index + 1 - first.index;
        let group = count.div_ceil(limits.max_array_size.max(1)).max(1);
        let cpu_s = tasks
            .chunks(group)
            .map(|g| g.iter().map(|t| t.cost.cpu_s).sum::<f64>())
            .fold(0.0, f64::max);
        v.push(Job {
            name,
            stage,
            first: first.index,
            count,
            group,
            after,
            cpu_s,
            time_s: time_limit(c, parallel(stage), cpu_s, limits.cpus_per_task),
            mem_mib: mem_limit(c, &tasks, limits.cpus_per_task),
        });
    };
    let mut prev: Vec<String> = Vec::new();
    for st in Stage::WORK {
        let tasks = plan.stage(st);
        if !tasks.is_empty() {
            add(st.to_string(), st, tasks, prev.clone());
            prev = vec![st.to_string()];
        }
    }
    let mut merges = Vec::new();
    let all = plan.stage(Stage::Merge);
    for st in Stage::WORK {
        let mine: Vec<&Task> = all
            .iter()
            .copied()
            .filter(|t| matches!(t.kind, TaskKind::Merge { merges, .. } if merges == st))
            .collect();
        if mine.is_empty() {
            continue;
        }
        let name = format!("merge-{st}");
        let after = if plan.stage(st).is_empty() {
            Vec::new()
        } else {
            vec![st.to_string()]
        };
        add(name.clone(), Stage::Merge, mine, after);
        merges.push(name);
    }
    // Reconcile tasks list the tree: every writer has finished.
    let mut wait = merges;
    wait.extend(prev);
    add(
        "reconcile".into(),
        Stage::Reconcile,
        plan.stage(Stage::Reconcile),
        wait.clone(),
    );
    add(
        "fold".into(),
        Stage::Fold,
        plan.stage(Stage::Fold),
        vec!["reconcile".into()],
    );
    v
}

/// A time limit as Slurm takes it: `D-HH:MM:SS`.
pub fn slurm_time(s: u64) -> String {
    let (d, h, m, x) = (s / 86400, s / 3600 % 24, s / 60 % 60, s % 60);
    if d > 0 {
        format!("{d}-{h:02}:{m:02}:{x:02}")
    } else {
        format!("{h:02}:{m:02}:{x:02}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn elements_cover_every_task_once() {
        let j = Job {
            name: "x".into(),
            stage: Stage::Merge,
            first: 10,
            count: 7,
            group: 3,
            after: Vec::new(),
            cpu_s: 0.0,
            time_s: 0,
            mem_mib: 0,
        };
        assert_eq!(j.elements(), 3);
        let all: Vec<usize> = (0..j.elements()).flat_map(|e| j.tasks_of(e)).collect();
        assert_eq!(all, (10..17).collect::<Vec<_>>());
        assert_eq!(j.element_of(Stage::Merge, 16), Some(2));
        assert_eq!(j.element_of(Stage::Merge, 17), None);
        assert_eq!(j.element_of(Stage::Fits, 12), None);
        assert_eq!(slurm_time(90), "00:01:30");
        assert_eq!(slurm_time(90061), "1-01:01:01");
    }
}
