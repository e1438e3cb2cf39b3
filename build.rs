// Embeds the source revision so that provenance records name the exact build.
use std::process::Command;

fn git(args: &[&str]) -> Option<String> {
    Command::new("git")
        .args(args)
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
}

fn main() {
    // A build from a source tarball, or one that must name another revision (the
    // byte-identity check of a refactor against a baseline), sets it explicitly.
    println!("cargo:rerun-if-env-changed=FGMCAL_SOURCE_REVISION");
    if let Ok(rev) = std::env::var("FGMCAL_SOURCE_REVISION") {
        println!("cargo:rustc-env=FGMCAL_SOURCE_REVISION={rev}");
        return;
    }
    let rev = git(&["describe", "--always", "--dirty", "--abbrev=12"])
        .unwrap_or_else(|| "unknown".to_string());
    println!("cargo:rustc-env=FGMCAL_SOURCE_REVISION={rev}");
    // Rerun when what is built changes (the "-dirty") or the commit does. Not on
    // `.git/index`: `git describe --dirty` rewrites it, so every cargo command
    // after a build would rebuild the crate.
    for p in ["src", "schemas", "build.rs", "Cargo.toml", "Cargo.lock"] {
        println!("cargo:rerun-if-changed={p}");
    }
    // The git directory: `.git` itself, or elsewhere in a worktree (where `.git`
    // is a file); the branch's ref lives in the common directory.
    let git_dir = git(&["rev-parse", "--git-dir"]).unwrap_or_else(|| ".git".to_string());
    let common = git(&["rev-parse", "--git-common-dir"]).unwrap_or_else(|| git_dir.clone());
    println!("cargo:rerun-if-changed={git_dir}/HEAD");
    // A missing file would count as changed on every build.
    let packed = format!("{common}/packed-refs");
    if std::path::Path::new(&packed).exists() {
        println!("cargo:rerun-if-changed={packed}");
    }
    if let Some(r) = git(&["symbolic-ref", "-q", "HEAD"]) {
        println!("cargo:rerun-if-changed={common}/{r}");
    }
}
