// Embeds the source revision so that provenance records name the exact build.
use std::process::Command;

fn main() {
    // A build from a source tarball, or one that must name another revision (the
    // byte-identity check of a refactor against a baseline), sets it explicitly.
    println!("cargo:rerun-if-env-changed=FGMCAL_SOURCE_REVISION");
    if let Ok(rev) = std::env::var("FGMCAL_SOURCE_REVISION") {
        println!("cargo:rustc-env=FGMCAL_SOURCE_REVISION={rev}");
        return;
    }
    let rev = Command::new("git")
        .args(["describe", "--always", "--dirty", "--abbrev=12"])
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
        .unwrap_or_else(|| "unknown".to_string());
    println!("cargo:rustc-env=FGMCAL_SOURCE_REVISION={rev}");
    // The git directory: `.git` itself, or elsewhere in a worktree (where `.git`
    // is a file and `.git/HEAD` does not exist, which would rerun this every build).
    let git_dir = Command::new("git")
        .args(["rev-parse", "--git-dir"])
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
        .unwrap_or_else(|| ".git".to_string());
    println!("cargo:rerun-if-changed={git_dir}/HEAD");
    println!("cargo:rerun-if-changed={git_dir}/index");
}
