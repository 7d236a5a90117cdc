//! `stmr deploy bundle`: one installable archive per robot (its agent binary, Zenoh client
//! config, TLS material, bridge config and systemd units, with an `install.sh` that puts each
//! file where the units expect it), and one for the base station (router, relay, monitor).
//!
//! Every bundle is a directory `<name>/` with `files/` (the tree as installed: `files/etc/stmr/…`,
//! `files/etc/systemd/system/…`, `files/usr/local/bin/…`), `MANIFEST.sha256` (`sha256sum` format,
//! checked by `install.sh` before it changes anything) and `install.sh`, packed as
//! `<name>.tar.gz`. The site CA's key never goes into a bundle.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use sha2::{Digest, Sha256};

use crate::render::{BIN, ETC, Rendered};

/// Why a bundle could not be made.
#[derive(Debug, thiserror::Error)]
pub enum BundleError {
    #[error("{}: {source}", .path.display())]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{what} {} is missing: {hint}", .path.display())]
    Missing { what: String, path: PathBuf, hint: String },
    #[error("tar failed for {}: {reason}", .path.display())]
    Tar { path: PathBuf, reason: String },
    #[error("{} exists already: bundles are written into a directory claimed for them", .0.display())]
    Exists(PathBuf),
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> BundleError + '_ {
    move |source| BundleError::Io { path: path.to_path_buf(), source }
}

/// One file of a bundle: where it is installed (absolute), its bytes and its mode.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Entry {
    pub installed: PathBuf,
    pub bytes: Vec<u8>,
    pub mode: u32,
}

/// Where a rendered file of `dir` (`robot-3`, `base`) is installed: units under
/// `/etc/systemd/system/`, everything else under `/etc/stmr/`, as the rendered units expect.
fn installed_path(rendered: &Path, dir: &str) -> Option<PathBuf> {
    let rel = rendered.strip_prefix(dir).ok()?;
    let is_unit = rel.extension().is_some_and(|e| e == "service");
    Some(if is_unit { PathBuf::from("/etc/systemd/system").join(rel) } else { PathBuf::from(ETC).join(rel) })
}

/// The entries of bundle `dir` (`robot-<k>` or `base`): its rendered files, and the binaries
/// (name, path on this machine) installed into `/usr/local/bin/`.
pub fn entries(rendered: &[Rendered], dir: &str, binaries: &[(&str, &Path)]) -> Result<Vec<Entry>, BundleError> {
    let mut out: Vec<Entry> = rendered
        .iter()
        .filter_map(|f| {
            let installed = installed_path(&f.path, dir)?;
            Some(Entry {
                installed,
                bytes: f.contents.clone().into_bytes(),
                mode: if f.private { 0o600 } else { 0o644 },
            })
        })
        .collect();
    for (name, path) in binaries {
        let bytes = std::fs::read(path).map_err(|e| match e.kind() {
            std::io::ErrorKind::NotFound => BundleError::Missing {
                what: format!("the {name} binary"),
                path: path.to_path_buf(),
                hint: "build it first (for a robot: deploy/cross/build-aarch64.sh), or name it with --agent".into(),
            },
            _ => BundleError::Io { path: path.to_path_buf(), source: e },
        })?;
        out.push(Entry { installed: PathBuf::from(BIN).join(name), bytes, mode: 0o755 });
    }
    out.sort_by(|a, b| a.installed.cmp(&b.installed));
    Ok(out)
}

/// Hex SHA-256 of `bytes`.
#[must_use]
pub fn sha256(bytes: &[u8]) -> String {
    Sha256::digest(bytes).iter().fold(String::with_capacity(64), |mut s, b| {
        let _ = write!(s, "{b:02x}");
        s
    })
}

/// `MANIFEST.sha256`: one `sha256  files/<path>` line per entry, as `sha256sum -c` reads it.
#[must_use]
pub fn manifest(entries: &[Entry]) -> String {
    entries.iter().fold(String::new(), |mut s, e| {
        let rel = e.installed.strip_prefix("/").unwrap_or(&e.installed);
        let _ = writeln!(s, "{}  files/{}", sha256(&e.bytes), rel.display());
        s
    })
}

/// The bundle's `install.sh`: verify, then install each file with its mode (idempotent: an
/// identical file is left alone), refusing to replace a changed configuration file without
/// `--force` (binaries are always replaced); `--dry-run` says what it would do; `--root DIR`
/// installs under DIR instead of `/` (and then does not touch systemd).
#[must_use]
pub fn install_script(name: &str, units: &[String]) -> String {
    let units = units.join(" ");
    format!(
        r#"#!/bin/sh
# Install the STMR bundle {name}: ./install.sh [--dry-run] [--force] [--root DIR]
set -eu
here=$(cd "$(dirname "$0")" && pwd)
root=/
dry=0
force=0
while [ $# -gt 0 ]; do
    case "$1" in
        --dry-run) dry=1 ;;
        --force) force=1 ;;
        --root) root="$2"; shift ;;
        -h|--help) sed -n 2p "$0"; exit 0 ;;
        *) echo "install.sh: unknown argument $1" >&2; exit 64 ;;
    esac
    shift
done
cd "$here"
if ! sha256sum --quiet --strict -c MANIFEST.sha256; then
    echo "install.sh: the bundle does not match its MANIFEST.sha256: it is damaged or was changed; nothing installed" >&2
    exit 65
fi
mode_of() {{
    case "$1" in
        */bin/*) echo 755 ;;
        *-key.pem) echo 600 ;;
        *) echo 644 ;;
    esac
}}
# First every check, then every change: a refusal changes nothing.
refused=0
while read -r sum path; do
    dest="${{root%/}}/${{path#files/}}"
    if [ -e "$dest" ] && ! cmp -s "$path" "$dest"; then
        case "$dest" in
            */bin/*) ;;
            *) if [ "$force" = 0 ]; then echo "install.sh: $dest differs from this bundle's (changed by hand?); give --force to replace it" >&2; refused=1; fi ;;
        esac
    fi
done < MANIFEST.sha256
[ "$refused" = 0 ] || exit 73
changed=0
while read -r sum path; do
    dest="${{root%/}}/${{path#files/}}"
    if [ -e "$dest" ] && cmp -s "$path" "$dest"; then
        echo "unchanged $dest"
        continue
    fi
    echo "install   $dest"
    changed=1
    [ "$dry" = 1 ] && continue
    mkdir -p "$(dirname "$dest")"
    tmp="$dest.stmr-new"
    cp "$path" "$tmp"
    chmod "$(mode_of "$dest")" "$tmp"
    mv -f "$tmp" "$dest"
done < MANIFEST.sha256
if [ "$dry" = 1 ]; then
    echo "(dry run: nothing was changed)"
elif [ "$root" = / ] && [ "$changed" = 1 ] && command -v systemctl >/dev/null 2>&1; then
    systemctl daemon-reload
    echo "installed; start with: sudo systemctl enable --now {units}"
else
    echo "installed under $root"
fi
"#
    )
}

/// Write bundle `name` (its tree, manifest and install script) under `out`, and pack it as
/// `out/<name>.tar.gz` with the system's `tar`. Returns the archive's path. `out` has been
/// claimed (`stmr_rundir::output`), so the bundle's tree is not there yet.
pub fn write(out: &Path, name: &str, entries: &[Entry], units: &[String]) -> Result<PathBuf, BundleError> {
    use std::os::unix::fs::PermissionsExt as _;
    let dir = out.join(name);
    if dir.exists() {
        return Err(BundleError::Exists(dir));
    }
    for e in entries {
        let rel = e.installed.strip_prefix("/").unwrap_or(&e.installed);
        let path = dir.join("files").join(rel);
        if let Some(parent) = path.parent() {
            std::fs::create_dir_all(parent).map_err(io(parent))?;
        }
        std::fs::write(&path, &e.bytes).map_err(io(&path))?;
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(e.mode)).map_err(io(&path))?;
    }
    let m = dir.join("MANIFEST.sha256");
    std::fs::write(&m, manifest(entries)).map_err(io(&m))?;
    let script = dir.join("install.sh");
    std::fs::write(&script, install_script(name, units)).map_err(io(&script))?;
    std::fs::set_permissions(&script, std::fs::Permissions::from_mode(0o755)).map_err(io(&script))?;
    let archive = out.join(format!("{name}.tar.gz"));
    let o = std::process::Command::new("tar")
        .arg("-czf")
        .arg(&archive)
        .arg("-C")
        .arg(out)
        .arg(name)
        .output()
        .map_err(io(&archive))?;
    if !o.status.success() {
        return Err(BundleError::Tar { path: archive, reason: String::from_utf8_lossy(&o.stderr).trim().to_owned() });
    }
    Ok(archive)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sha256_of_known_inputs() {
        assert_eq!(sha256(b""), "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855");
        assert_eq!(sha256(b"abc"), "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
    }

    #[test]
    fn rendered_files_go_where_the_units_expect_them() {
        let r = |p: &str, private| Rendered { path: PathBuf::from(p), contents: p.to_owned(), private };
        let rendered = [
            r("robot-3/agent.env", false),
            r("robot-3/stmr-agent.service", false),
            r("robot-3/tls/robot-3-key.pem", true),
            r("robot-4/agent.env", false),
            r("ca/ca-key.pem", true),
            r("base/fleet.toml", false),
        ];
        let e = entries(&rendered, "robot-3", &[]).unwrap();
        let paths: Vec<(String, u32)> = e.iter().map(|e| (e.installed.display().to_string(), e.mode)).collect();
        assert_eq!(
            paths,
            [
                ("/etc/stmr/agent.env".to_owned(), 0o644),
                ("/etc/stmr/tls/robot-3-key.pem".to_owned(), 0o600),
                ("/etc/systemd/system/stmr-agent.service".to_owned(), 0o644),
            ]
        );
        assert!(manifest(&e).lines().all(|l| l.len() > 66 && l[64..].starts_with("  files/etc/")), "{}", manifest(&e));
        let missing = entries(&rendered, "robot-3", &[("stmr-agent", Path::new("/nonexistent/stmr-agent"))]);
        assert!(matches!(missing, Err(BundleError::Missing { .. })));
    }
}
