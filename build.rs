//! Records `git describe` (when the source is a git checkout) for the
//! `gantry-tune` binary's best.json; builds without git are unaffected.
use std::process::Command;

fn main() {
    println!("cargo:rerun-if-changed=.git/HEAD");
    println!("cargo:rerun-if-changed=.git/refs");
    if let Ok(out) = Command::new("git")
        .args(["describe", "--always", "--dirty", "--tags"])
        .output()
    {
        if out.status.success() {
            let s = String::from_utf8_lossy(&out.stdout).trim().to_string();
            if !s.is_empty() {
                println!("cargo:rustc-env=GANTRY_GIT_DESCRIBE={s}");
            }
        }
    }
}
