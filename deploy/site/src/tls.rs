//! Secured deployments (SPEC §9): a site CA, one certificate per Zenoh identity, and the site
//! router's access control, for `stmr deploy render`.
//!
//! Identities are certificate common names (CN), which the router's ACL matches. Each has a
//! role of the key table ([`stmr_proto::keys::TABLE`]), which alone decides what it may write
//! and read of `stmr/<swarm>/…`:
//!
//! | CN | process | role |
//! |---|---|---|
//! | `robot-<k>` | `stmr-agent --id k` | [`Role::Agent`], keys of id k only |
//! | `relay` | `stmr-world relay` | [`Role::World`], and every robot's `cmd_vel` |
//! | `monitor` | `stmr-monitor` | [`Role::Monitor`] |
//! | `bridge-<k>` | zenoh-bridge-ros2dds or rmw_zenohd of robot k | none: robot k's odometry and `cmd_vel` (the fleet's keys) |
//!
//! Every rule is an allow rule under `default_permission: "deny"`; a process with no certificate
//! of the site CA cannot open a link at all (mutual TLS).

use std::net::SocketAddr;
use std::str::FromStr as _;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use rcgen::{
    BasicConstraints, CertificateParams, DistinguishedName, DnType, ExtendedKeyUsagePurpose, IsCa, Issuer, KeyPair,
    KeyUsagePurpose,
};
use serde_json::{Value, json};
use stmr_config::fleet::{Fleet, Robot};
use stmr_proto::keys::{KeyError, Kind, Role, Swarm};
use zenoh::config::EndPoint;

/// Why credentials could not be made.
#[derive(Debug, thiserror::Error)]
pub enum TlsError {
    #[error("router endpoint {endpoint:?}: {reason}")]
    Endpoint { endpoint: String, reason: String },
    #[error("the site CA: {0}")]
    Ca(String),
    #[error("certificate of {cn}: {source}")]
    Cert { cn: String, source: rcgen::Error },
    #[error("the fleet's swarm: {0}")]
    Swarm(#[from] KeyError),
}

/// A certificate and its private key, both PEM.
#[derive(Debug, Clone)]
pub struct Credential {
    /// The certificate's common name: the identity the router's ACL knows it by.
    pub cn: String,
    pub cert_pem: String,
    pub key_pem: String,
}

/// The site CA: its certificate (public, installed everywhere) and its key (kept off the robots).
#[derive(Debug)]
pub struct SiteCa {
    pub cert_pem: String,
    pub key_pem: String,
    issuer: Issuer<'static, KeyPair>,
}

/// Certificates are valid from one day before they were made (clock skew between machines).
const SKEW: Duration = Duration::from_secs(86_400);

fn validity(params: &mut CertificateParams, days: u32) {
    let now = SystemTime::now().duration_since(UNIX_EPOCH).unwrap_or_default();
    let epoch = rcgen::date_time_ymd(1970, 1, 1);
    params.not_before = epoch + now.saturating_sub(SKEW);
    params.not_after = epoch + now + Duration::from_secs(86_400 * u64::from(days));
}

fn name(cn: &str) -> DistinguishedName {
    let mut dn = DistinguishedName::new();
    dn.push(DnType::OrganizationName, "STMR swarm site");
    dn.push(DnType::CommonName, cn);
    dn
}

impl SiteCa {
    /// A new CA valid for `days`.
    pub fn generate(days: u32) -> Result<Self, TlsError> {
        let cert_err = |source| TlsError::Cert { cn: "STMR site CA".into(), source };
        let key = KeyPair::generate().map_err(cert_err)?;
        let mut params = CertificateParams::default();
        params.distinguished_name = name("STMR site CA");
        params.is_ca = IsCa::Ca(BasicConstraints::Constrained(0));
        params.key_usages = vec![KeyUsagePurpose::KeyCertSign, KeyUsagePurpose::CrlSign];
        validity(&mut params, days);
        let cert = params.self_signed(&key).map_err(cert_err)?;
        let key_pem = key.serialize_pem();
        Ok(Self { cert_pem: cert.pem(), key_pem, issuer: Issuer::new(params, key) })
    }

    /// An existing CA, from its certificate and private key (PEM), e.g. to rotate one robot's
    /// certificate without replacing every other one.
    pub fn load(cert_pem: &str, key_pem: &str) -> Result<Self, TlsError> {
        let key = KeyPair::from_pem(key_pem).map_err(|e| TlsError::Ca(format!("private key: {e}")))?;
        let issuer = Issuer::from_ca_cert_pem(cert_pem, key).map_err(|e| TlsError::Ca(format!("certificate: {e}")))?;
        Ok(Self { cert_pem: cert_pem.to_owned(), key_pem: key_pem.to_owned(), issuer })
    }

    fn leaf(
        &self,
        cn: &str,
        sans: &[String],
        usage: ExtendedKeyUsagePurpose,
        days: u32,
    ) -> Result<Credential, TlsError> {
        let cert_err = |source| TlsError::Cert { cn: cn.to_owned(), source };
        let key = KeyPair::generate().map_err(cert_err)?;
        let mut params = CertificateParams::new(sans.to_vec()).map_err(cert_err)?;
        params.distinguished_name = name(cn);
        params.is_ca = IsCa::ExplicitNoCa;
        params.key_usages = vec![KeyUsagePurpose::DigitalSignature];
        params.extended_key_usages = vec![usage];
        params.use_authority_key_identifier_extension = true;
        validity(&mut params, days);
        let cert = params.signed_by(&key, &self.issuer).map_err(cert_err)?;
        Ok(Credential { cn: cn.to_owned(), cert_pem: cert.pem(), key_pem: key.serialize_pem() })
    }

    /// The router's certificate: a TLS server for every name in `sans`.
    pub fn server(&self, sans: &[String], days: u32) -> Result<Credential, TlsError> {
        self.leaf("router", sans, ExtendedKeyUsagePurpose::ServerAuth, days)
    }

    /// A client certificate with common name `cn`.
    pub fn client(&self, cn: &str, days: u32) -> Result<Credential, TlsError> {
        self.leaf(cn, &[], ExtendedKeyUsagePurpose::ClientAuth, days)
    }
}

/// The site router's endpoint from a fleet file (`tcp/10.0.0.1:7447`, `tls/[fd00::1]:7447`,
/// `tcp/base.local:7447#iface=wlan0`), parsed by zenoh's [`EndPoint`], with the host and port of
/// its address.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RouterEndpoint {
    endpoint: EndPoint,
    /// Host name or IP address, without the brackets of an IPv6 address.
    pub host: String,
    pub port: u16,
}

impl RouterEndpoint {
    pub fn parse(endpoint: &str) -> Result<Self, TlsError> {
        let bad = |reason: &str| TlsError::Endpoint { endpoint: endpoint.to_owned(), reason: reason.to_owned() };
        let parsed = EndPoint::from_str(endpoint).map_err(|e| bad(&e.to_string()))?;
        let address = parsed.address();
        let (host, port) = match address.as_str().parse::<SocketAddr>() {
            Ok(ip) => (ip.ip().to_string(), ip.port()),
            Err(_) => {
                // A host name: `name:port` (an IP address of any form parsed above).
                let (host, port) = address.as_str().rsplit_once(':').ok_or_else(|| bad("no port"))?;
                let name = !host.is_empty() && !host.contains([':', '[', ']']);
                if !name {
                    return Err(bad("no host name or IP address"));
                }
                (host.to_owned(), port.parse().map_err(|_| bad("the port is not a number of 0–65535"))?)
            }
        };
        Ok(Self { endpoint: parsed, host, port })
    }

    /// The endpoint's protocol: `tcp`, `tls`, `udp`, …
    #[must_use]
    pub fn protocol(&self) -> &str {
        self.endpoint.protocol().as_str()
    }

    /// The same router over `protocol`, with the endpoint's metadata and configuration
    /// (`tls/10.0.0.1:7447` of `tcp/10.0.0.1:7447`).
    pub fn with_protocol(&self, protocol: &str) -> Result<String, TlsError> {
        let e = &self.endpoint;
        EndPoint::new(protocol, e.address(), e.metadata(), e.config())
            .map(|e| e.to_string())
            .map_err(|err| TlsError::Endpoint { endpoint: e.to_string(), reason: format!("over {protocol}: {err}") })
    }
}

impl std::fmt::Display for RouterEndpoint {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        self.endpoint.fmt(f)
    }
}

/// The common name of robot `id`'s agent.
#[must_use]
pub fn robot_cn(id: u32) -> String {
    format!("robot-{id}")
}

/// The common name of robot `id`'s ROS bridge (zenoh-bridge-ros2dds or rmw_zenohd).
#[must_use]
pub fn bridge_cn(id: u32) -> String {
    format!("bridge-{id}")
}

/// Common name of the base station's relay.
pub const RELAY_CN: &str = "relay";
/// Common name of a monitor.
pub const MONITOR_CN: &str = "monitor";

/// What one identity may do: (flow, message kinds, key expressions).
type Grant = (&'static str, &'static [&'static str], Vec<String>);

const PUT: &[&str] = &["put"];
const SUB: &[&str] = &["declare_subscriber"];
const QUERY: &[&str] = &["query"];
const REPLY: &[&str] = &["reply"];
const QUERYABLE: &[&str] = &["declare_queryable", "reply"];
const TOKEN: &[&str] = &["liveliness_token"];
const LIVELINESS_SUB: &[&str] = &["declare_liveliness_subscriber", "liveliness_query"];
/// Declarations the router passes on to a client so that its publishers and queriers know who
/// listens (no data): every identity of the swarm may learn them.
const DECLARATIONS: &[&str] = &["declare_subscriber", "declare_queryable"];

/// The roles of the key table that have an identity in a deployment: the relay (the world of
/// real robots), the monitor and the agents. The launcher (`stmr up`) and tools have none.
const fn deployed(role: Role) -> bool {
    matches!(role, Role::World | Role::Agent | Role::Monitor)
}

/// What the key table lets `role` (agent `id`) do with the keys of `swarm`: ingress for what it
/// writes and reads, egress for what the router delivers to it.
fn grants_keys(swarm: &Swarm, role: Role, id: Option<u32>) -> Vec<Grant> {
    let mut grants = Vec::new();
    for (spec, expr) in swarm.writes(role, id) {
        match spec.kind {
            Kind::Publication => grants.push(("ingress", PUT, vec![expr])),
            Kind::Token => grants.push(("ingress", TOKEN, vec![expr])),
            Kind::Queryable => {
                grants.push(("ingress", QUERYABLE, vec![expr]));
                // The router passes its readers' queries (of the readers' expression) on to it.
                if spec.readers.iter().copied().any(deployed) {
                    grants.push(("egress", QUERY, vec![swarm.read_expr(spec.family)]));
                }
            }
        }
    }
    for (spec, expr) in swarm.reads(role, id) {
        let (request, delivery) = match spec.kind {
            Kind::Publication => (SUB, PUT),
            Kind::Token => (LIVELINESS_SUB, TOKEN),
            Kind::Queryable => (QUERY, REPLY),
        };
        grants.push(("ingress", request, vec![expr.clone()]));
        grants.push(("egress", delivery, vec![expr]));
    }
    grants.push(("egress", DECLARATIONS, vec![swarm.all()]));
    grants
}

/// What the relay subscribes to for odometry: wider than the robots' keys (it counts samples of
/// unknown namespaces), so the rules that concern its subscription must name these.
fn relay_odom(fleet: &Fleet) -> Vec<String> {
    stmr_world::odometry::OdomRoutes::subscriptions(fleet).into_iter().collect()
}

fn grants_bridge(fleet: &Fleet, r: &Robot) -> Vec<Grant> {
    vec![
        ("ingress", PUT, vec![r.odom_subscription()]),
        ("ingress", SUB, vec![r.cmd_vel_key()]),
        ("egress", PUT, vec![r.cmd_vel_key()]),
        ("egress", SUB, [vec![r.odom_subscription()], relay_odom(fleet)].concat()),
    ]
}

/// The relay: the world's keys, and the robots' ROS 2 keys it bridges (odometry in, `cmd_vel`
/// out), which are the fleet's and not the key table's.
fn grants_relay(swarm: &Swarm, fleet: &Fleet) -> Vec<Grant> {
    let cmd_vel: Vec<String> = fleet.robots.iter().map(Robot::cmd_vel_key).collect();
    let mut grants = grants_keys(swarm, Role::World, None);
    grants.extend([
        ("ingress", PUT, cmd_vel.clone()),
        ("ingress", SUB, relay_odom(fleet)),
        ("egress", PUT, fleet.robots.iter().map(Robot::odom_subscription).collect()),
        ("egress", DECLARATIONS, cmd_vel),
    ]);
    grants
}

/// One grant per flow and kinds of message: the key expressions of grants that share them, in
/// order, each once.
fn merged(grants: Vec<Grant>) -> Vec<Grant> {
    let mut out: Vec<Grant> = Vec::new();
    for (flow, messages, keys) in grants {
        let i = match out.iter().position(|(f, m, _)| *f == flow && *m == messages) {
            Some(i) => i,
            None => {
                out.push((flow, messages, Vec::new()));
                out.len() - 1
            }
        };
        for k in keys {
            if !out[i].2.contains(&k) {
                out[i].2.push(k);
            }
        }
    }
    out
}

/// Every identity of `fleet` with what it may do.
fn identities(fleet: &Fleet) -> Result<Vec<(String, Vec<Grant>)>, TlsError> {
    let swarm = Swarm::new(&fleet.swarm)?;
    let mut all = vec![
        (RELAY_CN.to_owned(), grants_relay(&swarm, fleet)),
        (MONITOR_CN.to_owned(), grants_keys(&swarm, Role::Monitor, None)),
    ];
    for r in &fleet.robots {
        all.push((robot_cn(r.id), grants_keys(&swarm, Role::Agent, Some(r.id))));
        all.push((bridge_cn(r.id), grants_bridge(fleet, r)));
    }
    Ok(all.into_iter().map(|(cn, grants)| (cn, merged(grants))).collect())
}

/// The router's `access_control` section (zenoh 1.x ACL) for `fleet`: deny by default; each
/// identity (certificate common name) gets exactly the allow rules the key table
/// ([`stmr_proto::keys::TABLE`]) and the fleet's robots give it.
pub fn access_control(fleet: &Fleet) -> Result<Value, TlsError> {
    Ok(acl(identities(fleet)?))
}

/// Common name of the world of a local run (`stmr up --secure`).
pub const WORLD_CN: &str = "world";
/// Common name of the launcher of a local run (it follows the clock for its progress bar).
pub const LAUNCHER_CN: &str = "launcher";

/// Common name of agent `id` of a local run.
#[must_use]
pub fn agent_cn(id: u32) -> String {
    format!("agent-{id}")
}

/// The access control of a local run of `agents` agents in `swarm` (no robots): the world, the
/// monitor, the launcher and each agent, each with what the key table gives its role.
pub fn local_access_control(swarm: &Swarm, agents: u32) -> Value {
    let mut all = vec![
        (WORLD_CN.to_owned(), grants_keys(swarm, Role::World, None)),
        (MONITOR_CN.to_owned(), grants_keys(swarm, Role::Monitor, None)),
        (LAUNCHER_CN.to_owned(), grants_keys(swarm, Role::Launcher, None)),
    ];
    all.extend((0..agents).map(|k| (agent_cn(k), grants_keys(swarm, Role::Agent, Some(k)))));
    acl(all.into_iter().map(|(cn, grants)| (cn, merged(grants))).collect())
}

/// Deny by default, and each identity's grants as allow rules.
fn acl(identities: Vec<(String, Vec<Grant>)>) -> Value {
    let (mut rules, mut subjects, mut policies) = (Vec::new(), Vec::new(), Vec::new());
    for (cn, grants) in identities {
        let mut ids = Vec::new();
        for (flow, messages, keys) in grants {
            // Unique: `merged` leaves no identity two grants of the same flow and messages.
            let id = format!("{cn} {flow} {}", messages.join("+"));
            rules.push(json!({
                "id": id, "permission": "allow", "flows": [flow], "messages": messages, "key_exprs": keys,
            }));
            ids.push(id);
        }
        subjects.push(json!({ "id": cn, "cert_common_names": [cn] }));
        policies.push(json!({ "id": cn, "rules": ids, "subjects": [cn] }));
    }
    json!({
        "enabled": true,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn router_endpoints() {
        let parts = |e: &str| RouterEndpoint::parse(e).map(|r| (r.protocol().to_owned(), r.host, r.port)).unwrap();
        assert_eq!(parts("tcp/192.168.1.10:7447"), ("tcp".into(), "192.168.1.10".into(), 7447));
        assert_eq!(parts("tls/base.local:7448"), ("tls".into(), "base.local".into(), 7448));
        assert_eq!(parts("tls/[fd00::1]:7447"), ("tls".into(), "fd00::1".into(), 7447));
        assert_eq!(parts("tcp/10.0.0.1:7447?iface=eth0"), ("tcp".into(), "10.0.0.1".into(), 7447));
        assert_eq!(parts("udp/10.0.0.1:7447#iface=wlan0"), ("udp".into(), "10.0.0.1".into(), 7447));
        for bad in [
            "tcp/:7447",
            "tcp/[fd00::1",
            "tcp/[fd00::1]",
            "tcp/fd00::1",
            "tcp/base.local",
            "10.0.0.1:7447",
            "tcp/",
            "tcp/h:99999",
            "tcp/h:x",
        ] {
            assert!(RouterEndpoint::parse(bad).is_err(), "{bad}");
        }
        let r = RouterEndpoint::parse("tcp/[fd00::1]:7447#iface=wlan0").unwrap();
        assert_eq!(r.with_protocol("tls").unwrap(), "tls/[fd00::1]:7447#iface=wlan0");
        assert_eq!(
            RouterEndpoint::parse("tcp/10.0.0.1:7447").unwrap().with_protocol("tls").unwrap(),
            "tls/10.0.0.1:7447"
        );
    }

    #[test]
    fn a_loaded_ca_signs_like_the_generated_one() {
        let ca = SiteCa::generate(30).unwrap();
        let again = SiteCa::load(&ca.cert_pem, &ca.key_pem).unwrap();
        let c = again.client("robot-3", 30).unwrap();
        assert!(c.cert_pem.starts_with("-----BEGIN CERTIFICATE-----") && c.key_pem.contains("PRIVATE KEY"));
        assert!(SiteCa::load("garbage", &ca.key_pem).is_err());
        assert!(SiteCa::load(&ca.cert_pem, "garbage").is_err());
    }

    fn fleet() -> Fleet {
        let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../fleets/turtlebot-5.toml")).unwrap();
        Fleet::from_toml_str(&text, "turtlebot-5.toml").unwrap()
    }

    /// Keys identity `cn` may send `message` on (ingress at the router).
    fn sends(acl: &Value, cn: &str, message: &str) -> Vec<String> {
        let policy = acl["policies"].as_array().unwrap().iter().find(|p| p["subjects"][0] == cn).unwrap();
        let ids: Vec<&str> = policy["rules"].as_array().unwrap().iter().map(|r| r.as_str().unwrap()).collect();
        let mut keys: Vec<String> = acl["rules"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|r| ids.contains(&r["id"].as_str().unwrap()))
            .filter(|r| r["flows"][0] == "ingress" && r["messages"].as_array().unwrap().iter().any(|m| m == message))
            .flat_map(|r| r["key_exprs"].as_array().unwrap().iter().map(|k| k.as_str().unwrap().to_owned()))
            .collect();
        keys.sort();
        keys
    }

    #[test]
    fn the_acl_lets_each_identity_send_only_its_own_keys() {
        let acl = access_control(&fleet()).unwrap();
        assert_eq!((acl["enabled"].as_bool(), acl["default_permission"].as_str()), (Some(true), Some("deny")));
        assert_eq!(sends(&acl, "robot-3", "put"), ["stmr/turtlebot/cmd/3"]);
        assert_eq!(sends(&acl, "robot-3", "liveliness_token"), ["stmr/turtlebot/alive/agent/3"]);
        assert_eq!(sends(&acl, "bridge-3", "put"), ["tb3/odom"]);
        let relay = sends(&acl, "relay", "put");
        assert!(relay.contains(&"tb3/cmd_vel".to_owned()) && relay.contains(&"stmr/turtlebot/frame".to_owned()));
        assert!(!relay.iter().any(|k| k.contains("/cmd/")), "{relay:?}");
        assert!(sends(&acl, "monitor", "put").is_empty());
        // Rule ids are unique, every subject is one common name, every policy names known rules.
        let ids: Vec<&str> = acl["rules"].as_array().unwrap().iter().map(|r| r["id"].as_str().unwrap()).collect();
        let mut unique = ids.clone();
        unique.sort_unstable();
        unique.dedup();
        assert_eq!(unique.len(), ids.len());
        assert_eq!(acl["subjects"].as_array().unwrap().len(), 2 + 2 * 5);
    }

    /// Whether key expression `pattern` (of a rule) includes the concrete key `key`: `*` is one
    /// chunk, `**` any number of chunks.
    fn includes(pattern: &str, key: &str) -> bool {
        fn go(p: &[&str], k: &[&str]) -> bool {
            match (p.first(), k.first()) {
                (None, None) => true,
                (Some(&"**"), _) => go(&p[1..], k) || (!k.is_empty() && go(p, &k[1..])),
                (Some(&c), Some(&kc)) => (c == "*" || c == kc) && go(&p[1..], &k[1..]),
                _ => false,
            }
        }
        go(&pattern.split('/').collect::<Vec<_>>(), &key.split('/').collect::<Vec<_>>())
    }

    /// Whether the ACL allows identity `cn` message `message` on the concrete key `key` in
    /// direction `flow`.
    fn allows(acl: &Value, cn: &str, flow: &str, message: &str, key: &str) -> bool {
        let Some(policy) = acl["policies"].as_array().unwrap().iter().find(|p| p["subjects"][0] == cn) else {
            return false;
        };
        let ids: Vec<&str> = policy["rules"].as_array().unwrap().iter().map(|r| r.as_str().unwrap()).collect();
        acl["rules"].as_array().unwrap().iter().filter(|r| ids.contains(&r["id"].as_str().unwrap())).any(|r| {
            r["permission"] == "allow"
                && r["flows"].as_array().unwrap().iter().any(|f| f == flow)
                && r["messages"].as_array().unwrap().iter().any(|m| m == message)
                && r["key_exprs"].as_array().unwrap().iter().any(|k| includes(k.as_str().unwrap(), key))
        })
    }

    #[test]
    fn key_expression_inclusion() {
        assert!(includes("a/*", "a/b") && !includes("a/*", "a/b/c") && !includes("a/*", "a"));
        assert!(includes("a/**", "a") && includes("a/**", "a/b/c") && !includes("a/**", "b/c"));
        assert!(includes("a/b", "a/b") && !includes("a/b", "a/c"));
    }

    /// The permissions of each identity, key by key (swarm `turtlebot`, robots 0–4, robot 3's
    /// namespace `tb3`).
    #[test]
    fn each_identity_may_do_exactly_its_part() {
        let acl = access_control(&fleet()).unwrap();
        let s = |k: &str| format!("stmr/turtlebot/{k}");
        let can = |cn: &str, flow: &str, message: &str, key: &str| allows(&acl, cn, flow, message, key);
        let (i, e) = ("ingress", "egress");

        // Agent 2 publishes its own command (with its attention report), nobody else's, nothing
        // of the world's, and no key outside the protocol (`attention/<id>` is gone).
        for (key, allowed) in [("cmd/2", true), ("attention/2", false), ("cmd/3", false), ("attention/3", false)] {
            assert_eq!(can("robot-2", i, "put", &s(key)), allowed, "robot-2 put {key}");
        }
        for key in ["frame", "clock", "pose/2", "drops/agent/2", "world/scenario"] {
            assert!(!can("robot-2", i, "put", &s(key)), "robot-2 put {key}");
        }
        assert!(can("robot-2", i, "liveliness_token", &s("alive/agent/2")));
        for key in ["alive/agent/3", "alive/world", "alive/monitor"] {
            assert!(!can("robot-2", i, "liveliness_token", &s(key)), "robot-2 token {key}");
        }
        assert!(can("robot-2", i, "declare_queryable", &s("drops/agent/2")));
        assert!(can("robot-2", i, "reply", &s("drops/agent/2")));
        for key in ["drops/agent/3", "drops/world", "world/scenario", "monitor/report"] {
            assert!(!can("robot-2", i, "declare_queryable", &s(key)), "robot-2 serves {key}");
            assert!(!can("robot-2", i, "reply", &s(key)), "robot-2 replies on {key}");
        }
        // It hears the frames and the clock, asks for the scenario, and is asked for its drops.
        for key in ["frame", "clock"] {
            assert!(can("robot-2", i, "declare_subscriber", &s(key)) && can("robot-2", e, "put", &s(key)), "{key}");
        }
        for key in ["cmd/3", "attention/3", "pose/3"] {
            assert!(!can("robot-2", i, "declare_subscriber", &s(key)), "robot-2 subscribes to {key}");
            assert!(!can("robot-2", e, "put", &s(key)), "robot-2 receives {key}");
        }
        assert!(can("robot-2", i, "query", &s("world/scenario")) && can("robot-2", e, "reply", &s("world/scenario")));
        assert!(!can("robot-2", i, "query", &s("monitor/report")) && !can("robot-2", i, "query", &s("drops/**")));
        assert!(can("robot-2", e, "query", &s("drops/**")));
        assert!(!can("robot-2", i, "declare_liveliness_subscriber", &s("alive/agent/3")));

        // The relay is the world: frames, clock, its token, scenario and drops; the robots' cmd_vel.
        for key in [s("frame"), s("clock"), "tb3/cmd_vel".to_owned()] {
            assert!(can("relay", i, "put", &key), "relay put {key}");
        }
        for key in ["cmd/0", "attention/0", "pose/0"] {
            assert!(!can("relay", i, "put", &s(key)), "relay put {key}");
        }
        assert!(can("relay", i, "declare_subscriber", &s("cmd/4")) && can("relay", e, "put", &s("cmd/4")));
        assert!(can("relay", i, "liveliness_token", &s("alive/world")));
        assert!(!can("relay", i, "liveliness_token", &s("alive/agent/0")));
        assert!(can("relay", i, "declare_liveliness_subscriber", &s("alive/agent/1")));
        assert!(can("relay", e, "liveliness_token", &s("alive/monitor")));
        for key in ["world/scenario", "drops/world"] {
            assert!(can("relay", i, "declare_queryable", &s(key)), "relay serves {key}");
        }
        assert!(!can("relay", i, "declare_queryable", &s("monitor/report")));
        assert!(can("relay", i, "query", &s("drops/**")) && can("relay", e, "reply", &s("drops/agent/1")));
        assert!(!can("relay", i, "query", &s("world/scenario")));

        // The monitor publishes nothing; it serves its report and drops, and listens.
        for key in ["frame", "clock", "cmd/0", "attention/0"] {
            assert!(!can("monitor", i, "put", &s(key)), "monitor put {key}");
        }
        for key in ["monitor/report", "drops/monitor"] {
            assert!(can("monitor", i, "declare_queryable", &s(key)), "monitor serves {key}");
        }
        assert!(!can("monitor", i, "declare_queryable", &s("world/scenario")));
        assert!(can("monitor", i, "liveliness_token", &s("alive/monitor")));
        assert!(!can("monitor", i, "liveliness_token", &s("alive/world")));
        for key in ["frame", "clock", "cmd/3"] {
            assert!(can("monitor", i, "declare_subscriber", &s(key)) && can("monitor", e, "put", &s(key)), "{key}");
        }
        assert!(!can("monitor", i, "declare_subscriber", &s("attention/3")));
        assert!(can("monitor", i, "query", &s("drops/**")) && can("monitor", i, "query", &s("world/scenario")));

        // No identity of the deployment queries the monitor's report (a tool needs its own subject).
        for cn in ["relay", "monitor", "robot-0", "robot-4", "bridge-0"] {
            assert!(!can(cn, i, "query", &s("monitor/report")), "{cn}");
        }
        // Robot 3's bridge: its robot's odometry in, its cmd_vel out; none of the swarm's keys.
        assert!(can("bridge-3", i, "put", "tb3/odom") && can("bridge-3", e, "put", "tb3/cmd_vel"));
        assert!(!can("bridge-3", i, "put", "tb2/odom") && !can("bridge-3", i, "put", &s("cmd/3")));
        assert!(!can("bridge-3", i, "declare_subscriber", &s("frame")));
        // Unknown identities may do nothing.
        assert!(!can("robot-5", i, "put", &s("cmd/5")));
    }
}
