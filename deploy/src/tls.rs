//! Secured deployments (SPEC §9): a site CA, one certificate per Zenoh identity, and the site
//! router's access control, for `stmr deploy render --tls`.
//!
//! Identities are certificate common names (CN), which the router's ACL matches:
//!
//! | CN | process | may send (ingress at the router) |
//! |---|---|---|
//! | `robot-<k>` | `stmr-agent --id k` | `cmd/k`, `attention/k`, token `alive/agent/k`, queryable `drops/agent/k` |
//! | `bridge-<k>` | zenoh-bridge-ros2dds or rmw_zenohd of robot k | robot k's odometry |
//! | `relay` | `stmr-world relay` | `frame`, `clock`, token `alive/world`, robots' `cmd_vel` |
//! | `monitor` | `stmr-monitor` | queryables `monitor/report`, `drops/monitor`, token `alive/monitor` |
//!
//! Every rule is an allow rule under `default_permission: "deny"`; a process with no certificate
//! of the site CA cannot open a link at all (mutual TLS).

use std::time::{Duration, SystemTime, UNIX_EPOCH};

use rcgen::{
    BasicConstraints, CertificateParams, DistinguishedName, DnType, ExtendedKeyUsagePurpose, IsCa, Issuer, KeyPair,
    KeyUsagePurpose,
};
use serde_json::{Value, json};
use stmr_config::fleet::{Fleet, Robot};

/// Why credentials could not be made.
#[derive(Debug, thiserror::Error)]
pub enum TlsError {
    #[error("router endpoint {0:?} has no host name or address for the router certificate")]
    NoHost(String),
    #[error("the site CA: {0}")]
    Ca(String),
    #[error("certificate of {cn}: {source}")]
    Cert { cn: String, source: rcgen::Error },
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

/// The host part of an endpoint such as `tcp/10.0.0.1:7447` or `tls/[fd00::1]:7447`.
pub fn endpoint_host(endpoint: &str) -> Result<String, TlsError> {
    let rest = endpoint.split_once('/').map_or(endpoint, |(_, r)| r);
    let rest = rest.split(['?', '#']).next().unwrap_or(rest);
    let host = match rest.strip_prefix('[') {
        Some(v6) => v6.split_once(']').map(|(h, _)| h),
        None => Some(rest.rsplit_once(':').map_or(rest, |(h, _)| h)),
    };
    match host {
        Some(h) if !h.is_empty() => Ok(h.to_owned()),
        _ => Err(TlsError::NoHost(endpoint.to_owned())),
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

fn grants_robot(p: &str, r: &Robot) -> Vec<Grant> {
    let k = r.id;
    vec![
        ("ingress", PUT, vec![format!("{p}/cmd/{k}"), format!("{p}/attention/{k}")]),
        ("ingress", TOKEN, vec![format!("{p}/alive/agent/{k}")]),
        ("ingress", QUERYABLE, vec![format!("{p}/drops/agent/{k}")]),
        ("ingress", SUB, vec![format!("{p}/frame"), format!("{p}/clock")]),
        ("ingress", QUERY, vec![format!("{p}/world/scenario")]),
        ("egress", PUT, vec![format!("{p}/frame"), format!("{p}/clock")]),
        ("egress", REPLY, vec![format!("{p}/world/scenario")]),
        ("egress", QUERY, vec![format!("{p}/drops/**")]),
        ("egress", DECLARATIONS, vec![format!("{p}/**")]),
    ]
}

/// What the relay subscribes to for odometry: wider than the robots' keys (it counts samples of
/// unknown namespaces), so the rules that concern its subscription must name these.
fn relay_odom(fleet: &Fleet) -> Vec<String> {
    stmr_world::relay::OdomRoutes::subscriptions(fleet).into_iter().collect()
}

fn grants_bridge(fleet: &Fleet, r: &Robot) -> Vec<Grant> {
    vec![
        ("ingress", PUT, vec![r.odom_subscription()]),
        ("ingress", SUB, vec![r.cmd_vel_key()]),
        ("egress", PUT, vec![r.cmd_vel_key()]),
        ("egress", SUB, [vec![r.odom_subscription()], relay_odom(fleet)].concat()),
    ]
}

fn grants_relay(p: &str, fleet: &Fleet) -> Vec<Grant> {
    let odom: Vec<String> = fleet.robots.iter().map(Robot::odom_subscription).collect();
    let cmd_vel: Vec<String> = fleet.robots.iter().map(Robot::cmd_vel_key).collect();
    let mut declarations = cmd_vel.clone();
    declarations.push(format!("{p}/**"));
    let mut subscriptions = relay_odom(fleet);
    subscriptions.extend([format!("{p}/cmd/*"), format!("{p}/attention/*")]);
    let mut puts = cmd_vel;
    puts.extend([format!("{p}/frame"), format!("{p}/clock")]);
    vec![
        ("ingress", PUT, puts),
        ("ingress", SUB, subscriptions),
        ("ingress", TOKEN, vec![format!("{p}/alive/world")]),
        ("ingress", LIVELINESS_SUB, vec![format!("{p}/alive/agent/*"), format!("{p}/alive/monitor")]),
        ("ingress", QUERYABLE, vec![format!("{p}/world/scenario"), format!("{p}/drops/world")]),
        ("ingress", QUERY, vec![format!("{p}/drops/**")]),
        ("egress", PUT, [odom, vec![format!("{p}/cmd/*"), format!("{p}/attention/*")]].concat()),
        ("egress", TOKEN, vec![format!("{p}/alive/agent/*"), format!("{p}/alive/monitor")]),
        ("egress", QUERY, vec![format!("{p}/world/scenario"), format!("{p}/drops/**")]),
        ("egress", REPLY, vec![format!("{p}/drops/**")]),
        ("egress", DECLARATIONS, declarations),
    ]
}

fn grants_monitor(p: &str) -> Vec<Grant> {
    vec![
        ("ingress", SUB, vec![format!("{p}/frame"), format!("{p}/attention/*"), format!("{p}/clock")]),
        ("ingress", LIVELINESS_SUB, vec![format!("{p}/alive/agent/*")]),
        ("ingress", QUERY, vec![format!("{p}/world/scenario"), format!("{p}/drops/**")]),
        ("ingress", QUERYABLE, vec![format!("{p}/monitor/report"), format!("{p}/drops/monitor")]),
        ("ingress", TOKEN, vec![format!("{p}/alive/monitor")]),
        ("egress", PUT, vec![format!("{p}/frame"), format!("{p}/attention/*"), format!("{p}/clock")]),
        ("egress", TOKEN, vec![format!("{p}/alive/agent/*")]),
        ("egress", REPLY, vec![format!("{p}/world/scenario"), format!("{p}/drops/**")]),
        ("egress", QUERY, vec![format!("{p}/drops/**")]),
        ("egress", DECLARATIONS, vec![format!("{p}/**")]),
    ]
}

/// Every identity of `fleet` with what it may do.
fn identities(fleet: &Fleet) -> Vec<(String, Vec<Grant>)> {
    let p = format!("{}/{}", stmr_proto::keys::ROOT, fleet.swarm);
    let mut all = vec![(RELAY_CN.to_owned(), grants_relay(&p, fleet)), (MONITOR_CN.to_owned(), grants_monitor(&p))];
    for r in &fleet.robots {
        all.push((robot_cn(r.id), grants_robot(&p, r)));
        all.push((bridge_cn(r.id), grants_bridge(fleet, r)));
    }
    all
}

/// The router's `access_control` section (zenoh 1.x ACL) for `fleet`: deny by default; each
/// identity (certificate common name) gets exactly the allow rules it needs.
#[must_use]
pub fn access_control(fleet: &Fleet) -> Value {
    let (mut rules, mut subjects, mut policies) = (Vec::new(), Vec::new(), Vec::new());
    for (cn, grants) in identities(fleet) {
        let mut ids = Vec::new();
        for (flow, messages, keys) in grants {
            // Unique: no identity has two grants of the same flow and messages.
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

/// [`access_control`] as JSON5 text indented for the router configuration: one rule, subject
/// or policy per line.
#[must_use]
pub fn access_control_json5(fleet: &Fleet) -> String {
    let acl = access_control(fleet);
    let list = |name: &str| {
        let items: Vec<String> =
            acl[name].as_array().map(|a| a.iter().map(|v| format!("      {v},\n")).collect()).unwrap_or_default();
        format!("    {name}: [\n{}    ],\n", items.concat())
    };
    format!(
        "{{\n    enabled: true,\n    default_permission: \"deny\",\n{}{}{}  }}",
        list("rules"),
        list("subjects"),
        list("policies")
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn endpoint_hosts() {
        assert_eq!(endpoint_host("tcp/192.168.1.10:7447").unwrap(), "192.168.1.10");
        assert_eq!(endpoint_host("tls/base.local:7447").unwrap(), "base.local");
        assert_eq!(endpoint_host("tls/[fd00::1]:7447").unwrap(), "fd00::1");
        assert_eq!(endpoint_host("tcp/10.0.0.1:7447?iface=eth0").unwrap(), "10.0.0.1");
        assert!(endpoint_host("tcp/:7447").is_err());
        assert!(endpoint_host("tcp/[fd00::1").is_err());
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
        let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/fleets/turtlebot-5.toml")).unwrap();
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
        let acl = access_control(&fleet());
        assert_eq!((acl["enabled"].as_bool(), acl["default_permission"].as_str()), (Some(true), Some("deny")));
        assert_eq!(sends(&acl, "robot-3", "put"), ["stmr/turtlebot/attention/3", "stmr/turtlebot/cmd/3"]);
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
}
