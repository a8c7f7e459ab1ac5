//! Writing the files a command was told to write. Each is written to a
//! temporary file in the same folder and renamed over the target once
//! complete, so that a full disk or an interrupted run leaves the old file
//! whole and two writers never interleave; and no output may be one of the
//! command's own inputs (the model, the data), which it would destroy.

use crate::diag::{Error, Result};
use std::io::{Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

/// An output being written: a temporary file beside `path` that becomes
/// `path` on [`Pending::commit`], and is deleted if dropped before.
pub struct Pending {
    tmp: tempfile::NamedTempFile,
    path: PathBuf,
}

impl Pending {
    pub fn create(path: &Path) -> Result<Pending> {
        let dir = match path.parent() {
            Some(d) if !d.as_os_str().is_empty() => d,
            _ => Path::new("."),
        };
        let mut builder = tempfile::Builder::new();
        builder.prefix(".msk-").suffix(".part");
        // A temporary file is private by default; the output gets the
        // permissions of any new file (0666 less the umask).
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            builder.permissions(std::fs::Permissions::from_mode(0o666));
        }
        let tmp = builder
            .tempfile_in(dir)
            .map_err(|e| Error::msg(format!("{}: cannot write: {e}", path.display())))?;
        Ok(Pending {
            tmp,
            path: path.to_path_buf(),
        })
    }

    /// Flushes the temporary file and renames it to the target.
    pub fn commit(mut self) -> Result<()> {
        let path = self.path;
        let err = |e: &dyn std::fmt::Display| {
            Error::msg(format!("{}: cannot write: {e}", path.display()))
        };
        self.tmp.flush().map_err(|e| err(&e))?;
        self.tmp.as_file().sync_all().map_err(|e| err(&e))?;
        self.tmp.persist(&path).map_err(|e| err(&e.error))?;
        Ok(())
    }

    pub fn path(&self) -> &Path {
        &self.path
    }
}

impl Write for Pending {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.tmp.write(buf)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.tmp.flush()
    }
}

impl Seek for Pending {
    fn seek(&mut self, pos: SeekFrom) -> std::io::Result<u64> {
        self.tmp.seek(pos)
    }
}

/// Writes `bytes` to `path` atomically.
pub fn write(path: &Path, bytes: impl AsRef<[u8]>) -> Result<()> {
    let mut p = Pending::create(path)?;
    p.write_all(bytes.as_ref())
        .map_err(|e| Error::msg(format!("{}: cannot write: {e}", path.display())))?;
    p.commit()
}

/// One file a command writes, with the flag that named it.
pub struct Output<'a> {
    pub flag: &'a str,
    pub path: &'a Path,
}

/// Refuses outputs that are one of the inputs (the same file by device and
/// inode, whatever the spelling of the path or a link) or that coincide
/// with each other. Called before any work, so nothing is computed in vain.
pub fn refuse_overlap(outputs: &[Output], inputs: &[&Path]) -> Result<()> {
    for (i, o) in outputs.iter().enumerate() {
        if let Some(inp) = inputs.iter().find(|inp| same(o.path, inp)) {
            return Err(Error::msg(format!(
                "{} {}: this is an input of the command ({}); writing it would destroy it: name another file",
                o.flag,
                o.path.display(),
                inp.display()
            )));
        }
        if let Some(other) = outputs[..i].iter().find(|p| same(o.path, p.path)) {
            return Err(Error::msg(format!(
                "{} {}: the same file as {} {}: name two different files",
                o.flag,
                o.path.display(),
                other.flag,
                other.path.display()
            )));
        }
    }
    Ok(())
}

/// The same file: identical by device and inode when both exist, else the
/// same path once the folder is resolved.
fn same(a: &Path, b: &Path) -> bool {
    if let Ok(s) = same_file::is_same_file(a, b) {
        return s;
    }
    match (resolved(a), resolved(b)) {
        (Some(x), Some(y)) => x == y,
        _ => a == b,
    }
}

/// A path with its folder made canonical (the file itself may not exist yet).
fn resolved(p: &Path) -> Option<PathBuf> {
    let name = p.file_name()?;
    let dir = match p.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    Some(std::fs::canonicalize(dir).ok()?.join(name))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_output_that_is_an_input_is_refused_under_another_spelling() {
        let dir = tempfile::tempdir().unwrap();
        let m = dir.path().join("m.msk");
        std::fs::write(&m, "model m\n").unwrap();
        let other = dir.path().join(".").join("m.msk");
        let out = [Output {
            flag: "-o",
            path: &other,
        }];
        let e = refuse_overlap(&out, &[&m]).unwrap_err().to_string();
        assert!(e.contains("is an input"), "{e}");
        assert_eq!(std::fs::read_to_string(&m).unwrap(), "model m\n");
    }

    #[test]
    fn two_outputs_naming_one_new_file_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        let a = dir.path().join("p.svg");
        let b = dir.path().join("x").join("..").join("p.svg");
        std::fs::create_dir(dir.path().join("x")).unwrap();
        let out = [
            Output {
                flag: "--plot",
                path: &a,
            },
            Output {
                flag: "--surface",
                path: &b,
            },
        ];
        assert!(refuse_overlap(&out, &[]).is_err());
    }

    #[test]
    fn an_uncommitted_write_leaves_the_old_file_and_no_litter() {
        let dir = tempfile::tempdir().unwrap();
        let f = dir.path().join("out.csv");
        std::fs::write(&f, "old").unwrap();
        {
            let mut p = Pending::create(&f).unwrap();
            p.write_all(b"half of the new").unwrap();
        }
        assert_eq!(std::fs::read_to_string(&f).unwrap(), "old");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
        write(&f, "new").unwrap();
        assert_eq!(std::fs::read_to_string(&f).unwrap(), "new");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }
}
