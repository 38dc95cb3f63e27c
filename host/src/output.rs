//! Output folders that never overwrite what the user already has unless asked.

use anyhow::{bail, Context, Result};
use std::path::Path;

/// Makes `dir` ready for writing: creates it if missing; if it exists and holds anything,
/// refuses unless `force` is set (then existing files are overwritten file by file, and
/// nothing else in the folder is deleted).
pub fn prepare_dir(dir: &Path, force: bool) -> Result<()> {
    if dir.exists() {
        if !dir.is_dir() {
            bail!("{}: exists and is not a folder", dir.display());
        }
        let non_empty = std::fs::read_dir(dir)
            .with_context(|| format!("{}: cannot list folder", dir.display()))?
            .next()
            .is_some();
        if non_empty && !force {
            bail!(
                "{}: folder is not empty; choose another --out or pass --force to overwrite",
                dir.display()
            );
        }
    } else {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("{}: cannot create folder", dir.display()))?;
    }
    Ok(())
}

/// Refuses to replace an existing file unless `force` is set.
pub fn check_file_writable(path: &Path, force: bool) -> Result<()> {
    if path.exists() && !force {
        bail!(
            "{}: file exists; pass --force to overwrite it",
            path.display()
        );
    }
    Ok(())
}

/// Writes a text file, naming it on failure.
pub fn write_text(path: &Path, text: &str) -> Result<()> {
    std::fs::write(path, text).with_context(|| format!("{}: cannot write", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn refuses_non_empty_folder_without_force() {
        let dir = std::env::temp_dir().join(format!("tod-output-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        prepare_dir(&dir, false).unwrap();
        prepare_dir(&dir, false).unwrap(); // empty: fine
        std::fs::write(dir.join("x"), b"keep").unwrap();
        let e = prepare_dir(&dir, false).unwrap_err().to_string();
        assert!(e.contains("not empty") && e.contains("--force"), "{e}");
        prepare_dir(&dir, true).unwrap();
        assert_eq!(std::fs::read(dir.join("x")).unwrap(), b"keep");
        assert!(check_file_writable(&dir.join("x"), false).is_err());
        assert!(check_file_writable(&dir.join("y"), false).is_ok());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
