//! Writing a site: the site CA (reused, so that a re-render keeps every installed certificate
//! valid), the rendered files (private keys readable by their owner only), and the bundles.

use std::path::{Path, PathBuf};

use stmr_config::fleet::{Fleet, KeyMapping};
use stmr_rundir::output::{self, OutputError};

use crate::bundle::{self, BundleError};
use crate::render::{self, Rendered, Tls};
use crate::tls::{SiteCa, TlsError};

#[derive(Debug, thiserror::Error)]
pub enum SiteError {
    #[error("{what} {}: {source}", .path.display())]
    Io { what: &'static str, path: PathBuf, source: std::io::Error },
    #[error("loading the site CA in {}: {source}", .path.display())]
    Ca { path: PathBuf, source: TlsError },
    #[error(transparent)]
    Tls(#[from] TlsError),
    #[error(transparent)]
    Bundle(#[from] BundleError),
    #[error(transparent)]
    Output(#[from] OutputError),
}

fn io<'a>(what: &'static str, path: &'a Path) -> impl FnOnce(std::io::Error) -> SiteError + 'a {
    move |source| SiteError::Io { what, path: path.to_owned(), source }
}

/// How a site is secured: `None` for an open one.
#[derive(Debug, Clone)]
pub struct Security {
    /// Other names or addresses of the router in its certificate.
    pub sans: Vec<String>,
    /// Validity of the process certificates (a new CA gets ten times this).
    pub days: u32,
}

/// The site's credentials: the CA of `out/ca/` when there is one, a new one otherwise, and
/// fresh certificates for every process. Returns whether the CA was reused.
pub fn credentials(out: &Path, security: &Security, fleet: &Fleet) -> Result<(Tls, bool), SiteError> {
    let (cert, key) = (out.join("ca/ca.pem"), out.join("ca/ca-key.pem"));
    let reused = cert.is_file() && key.is_file();
    let ca = if reused {
        let read = |p: &Path| std::fs::read_to_string(p).map_err(io("reading", p));
        SiteCa::load(&read(&cert)?, &read(&key)?).map_err(|source| SiteError::Ca { path: cert.clone(), source })?
    } else {
        SiteCa::generate(security.days.saturating_mul(10))?
    };
    Ok((Tls::issue(fleet, ca, &security.sans, security.days)?, reused))
}

/// Write one rendered file under `out`; a private key readable by its owner only.
pub fn write_rendered(out: &Path, f: &Rendered) -> Result<(), SiteError> {
    use std::io::Write as _;
    use std::os::unix::fs::{OpenOptionsExt as _, PermissionsExt as _};
    let path = out.join(&f.path);
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).map_err(io("creating", dir))?;
    }
    let mode = if f.private { 0o600 } else { 0o644 };
    let mut file = std::fs::OpenOptions::new()
        .write(true)
        .create(true)
        .truncate(true)
        .mode(mode)
        .open(&path)
        .map_err(io("writing", &path))?;
    // An existing file keeps its old mode on open: set it.
    file.set_permissions(std::fs::Permissions::from_mode(mode)).map_err(io("chmod", &path))?;
    file.write_all(f.contents.as_bytes()).map_err(io("writing", &path))?;
    Ok(())
}

/// What a render or a bundle wrote.
#[derive(Debug)]
pub struct Written {
    /// Files rendered (`render_to`), or archives with their sizes in bytes (`bundle_to`).
    pub files: usize,
    pub archives: Vec<(PathBuf, u64)>,
    /// Whether an existing site CA signed the certificates.
    pub ca_reused: bool,
}

/// `stmr deploy render`: claim `out` (the overwrite rule; the site CA is kept), then write every
/// file of the fleet's robots and base station.
pub fn render_to(
    out: &Path,
    fleet: &Fleet,
    fleet_text: &str,
    security: Option<&Security>,
    force: bool,
) -> Result<Written, SiteError> {
    output::claim(out, output::Layout::deployment(), force)?;
    let (tls, ca_reused) = match security {
        Some(s) => credentials(out, s, fleet).map(|(t, r)| (Some(t), r))?,
        None => (None, false),
    };
    let files = render::render(fleet, fleet_text, tls.as_ref())?;
    for f in &files {
        write_rendered(out, f)?;
    }
    // A directory that holds a private key is its owner's only.
    for dir in files.iter().filter(|f| f.private).filter_map(|f| out.join(&f.path).parent().map(PathBuf::from)) {
        use std::os::unix::fs::PermissionsExt as _;
        std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o700)).map_err(io("chmod", &dir))?;
    }
    Ok(Written { files: files.len(), archives: Vec::new(), ca_reused })
}

/// `stmr deploy bundle`: render in memory, then one bundle per robot (with `agent`, the robot's
/// stmr-agent binary) and one for the base station (with the binaries of `base_bin`).
pub fn bundle_to(
    out: &Path,
    fleet: &Fleet,
    fleet_text: &str,
    security: Option<&Security>,
    force: bool,
    agent: &Path,
    base_bin: &Path,
) -> Result<Written, SiteError> {
    output::claim(out, output::Layout::deployment(), force)?;
    let (tls, ca_reused) = match security {
        Some(s) => credentials(out, s, fleet).map(|(t, r)| (Some(t), r))?,
        None => (None, false),
    };
    let rendered = render::render(fleet, fleet_text, tls.as_ref())?;
    // The site CA stays here, with its key, for the next render or bundle.
    for f in rendered.iter().filter(|f| f.path.starts_with("ca")) {
        write_rendered(out, f)?;
    }
    let mut archives = Vec::new();
    for r in &fleet.robots {
        let name = format!("robot-{}", r.id);
        let entries = bundle::entries(&rendered, &name, &[("stmr-agent", agent)])?;
        let mut units = vec!["stmr-agent".to_owned()];
        if r.mapping == KeyMapping::Ros2dds {
            units.push("zenoh-bridge-ros2dds".to_owned());
        }
        archives.push(bundle::write(out, &name, &entries, &units)?);
    }
    let bins: Vec<(&str, PathBuf)> =
        ["stmr", "stmr-world", "stmr-monitor"].iter().map(|n| (*n, base_bin.join(n))).collect();
    let bins: Vec<(&str, &Path)> = bins.iter().map(|(n, p)| (*n, p.as_path())).collect();
    let entries = bundle::entries(&rendered, "base", &bins)?;
    archives.push(bundle::write(out, "base", &entries, &["stmr-router".to_owned()])?);
    let archives =
        archives.into_iter().map(|a| (std::fs::metadata(&a).map_or(0, |m| m.len()), a)).map(|(n, a)| (a, n)).collect();
    Ok(Written { files: rendered.len(), archives, ca_reused })
}
