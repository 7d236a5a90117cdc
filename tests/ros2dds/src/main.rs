//! `stmr-ros2dds-bridge -c CONFIG.json5`: zenoh-bridge-ros2dds for the tests.
//!
//! Upstream's `zenoh-bridge-ros2dds` binary is not published; its `main.rs` only builds a Zenoh
//! runtime with the `ros2dds` plugin linked in statically. This does the same with the published
//! plugin crate, so the configuration file `stmr deploy render` writes for a robot
//! (`robot-<id>/zenoh-bridge-ros2dds.json5`) meets the real plugin and a real CycloneDDS:
//!
//! - the file is loaded as a whole Zenoh configuration, as `-c` does upstream;
//! - the environment the upstream binary reads is applied the same way: `ROS_DOMAIN_ID` overrides
//!   `plugins/ros2dds/domain`, `ROS_LOCALHOST_ONLY` sets `ros_localhost_only` (false when unset or
//!   false-y, as upstream always writes it), `ROS_AUTOMATIC_DISCOVERY_RANGE` and
//!   `ROS_STATIC_PEERS` set theirs; CycloneDDS itself reads `CYCLONEDDS_URI`;
//! - a configuration without a mode runs as a router (upstream's default);
//! - timestamping, the admin space and plugin loading are switched on, as upstream does.
//!
//! Upstream's other command-line options (`--connect`, `--namespace`, the REST plugin, …) are not
//! here: the rendered unit passes only `-c`, and the test must exercise the file, not options.

use std::process::ExitCode;

use zenoh::config::Config;
use zenoh::internal::plugins::PluginsManager;
use zenoh::internal::runtime::RuntimeBuilder;

type Error = Box<dyn std::error::Error + Send + Sync>;

const USAGE: &str = "usage: stmr-ros2dds-bridge -c CONFIG.json5";

/// The configuration file named by `-c FILE`, `--config FILE` or `--config=FILE`.
fn config_path(args: &[String]) -> Result<String, Error> {
    match args {
        [flag, path] if flag == "-c" || flag == "--config" => Ok(path.clone()),
        [arg] => match arg.strip_prefix("--config=") {
            Some(path) => Ok(path.to_owned()),
            None => Err(USAGE.into()),
        },
        _ => Err(USAGE.into()),
    }
}

/// A false-y value as clap's `FalseyValueParser` reads it (upstream's `ROS_LOCALHOST_ONLY`).
fn truthy(value: &str) -> bool {
    !matches!(value.trim().to_ascii_lowercase().as_str(), "" | "0" | "n" | "no" | "f" | "false" | "off")
}

/// The Zenoh configuration of the bridge: the file, amended as upstream amends it.
fn config(path: &str) -> Result<Config, Error> {
    let mut config = Config::from_file(path).map_err(|e| format!("{path}: {e}"))?;
    if config.get_json("mode").map_or(true, |m| m == "null") {
        config.insert_json5("mode", r#""router""#)?;
    }
    if config.get_json("plugins/rest").is_ok_and(|r| r != "null") {
        return Err(format!("{path}: this harness has no REST plugin (plugins/rest)").into());
    }
    if let Ok(domain) = std::env::var("ROS_DOMAIN_ID") {
        let domain: u32 = domain.trim().parse().map_err(|e| format!("ROS_DOMAIN_ID={domain:?}: {e}"))?;
        config.insert_json5("plugins/ros2dds/domain", &domain.to_string())?;
    }
    let localhost_only = std::env::var("ROS_LOCALHOST_ONLY").is_ok_and(|v| truthy(&v));
    config.insert_json5("plugins/ros2dds/ros_localhost_only", &localhost_only.to_string())?;
    for (var, key) in [
        ("ROS_AUTOMATIC_DISCOVERY_RANGE", "plugins/ros2dds/ros_automatic_discovery_range"),
        ("ROS_STATIC_PEERS", "plugins/ros2dds/ros_static_peers"),
    ] {
        if let Ok(value) = std::env::var(var) {
            config.insert_json5(key, &serde_json::Value::String(value).to_string())?;
        }
    }
    // Publications carry timestamps (the plugin's caches of TRANSIENT_LOCAL topics need them).
    config.insert_json5("timestamping/enabled", "true")?;
    config.insert_json5("adminspace/enabled", "true")?;
    config.insert_json5("plugins_loading/enabled", "true")?;
    Ok(config)
}

async fn run(path: &str) -> Result<(), Error> {
    let config = config(path)?;
    tracing::info!("zenoh-bridge-ros2dds (stmr-ros2dds-bridge) with {path}");
    let mut plugins = PluginsManager::static_plugins_only();
    plugins.declare_static_plugin::<zenoh_plugin_ros2dds::ROS2Plugin, &str>("ros2dds", true);
    let mut runtime = RuntimeBuilder::new(config).plugins_manager(plugins).build().await?;
    runtime.start().await?;
    std::future::pending::<()>().await;
    Ok(())
}

#[tokio::main]
async fn main() -> ExitCode {
    zenoh::init_log_from_env_or("z=info");
    let args: Vec<String> = std::env::args().skip(1).collect();
    let path = match config_path(&args) {
        Ok(p) => p,
        Err(e) => {
            eprintln!("{e}");
            return ExitCode::from(2);
        }
    };
    match run(&path).await {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("stmr-ros2dds-bridge: {e}");
            ExitCode::FAILURE
        }
    }
}
