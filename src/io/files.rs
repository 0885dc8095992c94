//! Writing run files so that an interrupted run never leaves a half-written one.

use std::io::Write;
use std::path::Path;

/// Writes to a temporary name beside `path`, syncs, then renames over `path`.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> anyhow::Result<()> {
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".tmp");
    let tmp = std::path::PathBuf::from(tmp);
    let mut f = std::fs::File::create(&tmp).map_err(|e| anyhow::anyhow!("{}: {e}", tmp.display()))?;
    f.write_all(bytes).map_err(|e| anyhow::anyhow!("{}: {e}", tmp.display()))?;
    f.sync_all()?;
    std::fs::rename(&tmp, path).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    Ok(())
}

/// The run folder a command writes to: `out` if given, else `runs/<kind>-<unix time>`; created.
pub fn run_folder(kind: &str, out: Option<std::path::PathBuf>) -> anyhow::Result<std::path::PathBuf> {
    let out = out.unwrap_or_else(|| {
        let stamp = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_secs()).unwrap_or(0);
        std::path::PathBuf::from("runs").join(format!("{kind}-{stamp}"))
    });
    std::fs::create_dir_all(&out).map_err(|e| anyhow::anyhow!("{}: cannot create the run folder: {e}", out.display()))?;
    Ok(out)
}
