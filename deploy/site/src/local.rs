//! A local run that strangers cannot join (`stmr up --secure`): a throwaway CA, one certificate
//! per process, mutual TLS on loopback and the key table's access control, in a private
//! directory that is removed when the run ends.

use std::path::{Path, PathBuf};

use serde_json::{Value, json};
use stmr_proto::keys::Swarm;

use crate::tls::{self, Credential, LAUNCHER_CN, MONITOR_CN, SiteCa, WORLD_CN, agent_cn};
use crate::write::SiteError;

/// How long the run's certificates are valid: a run, not a deployment.
const DAYS: u32 = 2;

/// The credentials and Zenoh configurations of one secured local run, in `dir` (mode 0700, keys
/// 0600). Dropping it removes the directory.
#[derive(Debug)]
pub struct LocalSecurity {
    dir: PathBuf,
}

fn io<'a>(what: &'static str, path: &'a Path) -> impl FnOnce(std::io::Error) -> SiteError + 'a {
    move |source| SiteError::Io { what, path: path.to_owned(), source }
}

/// Write `contents` to `path`, readable by its owner only.
fn private(path: &Path, contents: &str) -> Result<(), SiteError> {
    use std::io::Write as _;
    use std::os::unix::fs::OpenOptionsExt as _;
    let mut f = std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .mode(0o600)
        .open(path)
        .map_err(io("creating", path))?;
    f.write_all(contents.as_bytes()).map_err(io("writing", path))
}

impl LocalSecurity {
    /// Make a new CA, the router's certificate (for 127.0.0.1 and localhost) and one client
    /// certificate each for the world, the monitor, the launcher and `agents` agents, with their
    /// Zenoh configurations, in a new private directory under `parent`.
    pub fn create(parent: &Path, swarm: &Swarm, agents: u32) -> Result<Self, SiteError> {
        use std::os::unix::fs::DirBuilderExt as _;
        let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_nanos());
        let dir = parent.join(format!("stmr-secure-{}-{nanos}", std::process::id()));
        std::fs::DirBuilder::new().mode(0o700).create(&dir).map_err(io("creating", &dir))?;
        // From here on, a failure removes what was written.
        let this = Self { dir };
        let ca = SiteCa::generate(DAYS)?;
        private(&this.dir.join("ca.pem"), &ca.cert_pem)?;
        let router = ca.server(&["127.0.0.1".to_owned(), "localhost".to_owned()], DAYS)?;
        this.write_credential(&router)?;
        let router_config = json!({
            "transport": { "link": { "tls": {
                "root_ca_certificate": this.path("ca.pem"),
                "listen_certificate": this.path("router.pem"),
                "listen_private_key": this.path("router-key.pem"),
                "enable_mtls": true,
            } } },
            "access_control": tls::local_access_control(swarm, agents),
        });
        private(&this.router_config(), &json5(&router_config))?;
        let names = [WORLD_CN.to_owned(), MONITOR_CN.to_owned(), LAUNCHER_CN.to_owned()];
        for cn in names.into_iter().chain((0..agents).map(agent_cn)) {
            this.write_credential(&ca.client(&cn, DAYS)?)?;
            let config = json!({ "transport": { "link": { "tls": {
                "root_ca_certificate": this.path("ca.pem"),
                "enable_mtls": true,
                "connect_certificate": this.path(&format!("{cn}.pem")),
                "connect_private_key": this.path(&format!("{cn}-key.pem")),
                "verify_name_on_connect": true,
            } } } });
            private(&this.client_config(&cn), &json5(&config))?;
        }
        Ok(this)
    }

    fn path(&self, name: &str) -> String {
        self.dir.join(name).display().to_string()
    }

    fn write_credential(&self, c: &Credential) -> Result<(), SiteError> {
        private(&self.dir.join(format!("{}.pem", c.cn)), &c.cert_pem)?;
        private(&self.dir.join(format!("{}-key.pem", c.cn)), &c.key_pem)
    }

    /// The directory of the run's credentials.
    #[must_use]
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The router's configuration: TLS on its listen endpoints (given on its command line) and
    /// the run's access control.
    #[must_use]
    pub fn router_config(&self) -> PathBuf {
        self.dir.join("zenoh-router.json5")
    }

    /// The client configuration of identity `cn` (`world`, `monitor`, `launcher`, `agent-<k>`).
    #[must_use]
    pub fn client_config(&self, cn: &str) -> PathBuf {
        self.dir.join(format!("zenoh-{cn}.json5"))
    }
}

impl Drop for LocalSecurity {
    fn drop(&mut self) {
        // The keys go with the run; a directory already gone is no error.
        if let Err(e) = std::fs::remove_dir_all(&self.dir)
            && e.kind() != std::io::ErrorKind::NotFound
        {
            tracing::warn!(dir = %self.dir.display(), error = %e, "could not remove the run's credentials");
        }
    }
}

fn json5(v: &Value) -> String {
    format!("// Written by stmr up --secure for one run; removed when it ends.\n{v:#}\n")
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test
    use super::*;

    #[test]
    fn a_run_has_one_private_identity_per_process_and_takes_them_away() {
        use std::os::unix::fs::PermissionsExt as _;
        let tmp = tempfile::tempdir().unwrap();
        let swarm = Swarm::new("s").unwrap();
        let sec = LocalSecurity::create(tmp.path(), &swarm, 3).unwrap();
        let dir = sec.dir().to_owned();
        assert_eq!(std::fs::metadata(&dir).unwrap().permissions().mode() & 0o777, 0o700);
        for cn in ["world", "monitor", "launcher", "agent-0", "agent-2"] {
            let key = dir.join(format!("{cn}-key.pem"));
            assert_eq!(std::fs::metadata(&key).unwrap().permissions().mode() & 0o777, 0o600, "{cn}");
            let config = std::fs::read_to_string(sec.client_config(cn)).unwrap();
            assert!(config.contains(&format!("{cn}.pem")), "{config}");
        }
        assert!(!dir.join("agent-3.pem").exists());
        let router = std::fs::read_to_string(sec.router_config()).unwrap();
        // Agent 1 may put its own commands and nothing of the world's.
        assert!(router.contains("\"agent-1 ingress put\""), "{router}");
        assert!(router.contains("\"stmr/s/cmd/1\""), "{router}");
        assert!(router.contains("\"default_permission\": \"deny\""), "{router}");
        zenoh::Config::from_file(sec.router_config()).unwrap();
        zenoh::Config::from_file(sec.client_config("agent-0")).unwrap();
        drop(sec);
        assert!(!dir.exists(), "the keys outlived the run");
    }
}
