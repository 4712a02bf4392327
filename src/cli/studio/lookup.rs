//! What a request names, checked before anything acts on it: a built-in machine (a client
//! never names a profile file), a drawing the studio stored, a port it may open, the options
//! it may pass to the command line's parser. The handlers of every panel share these.

use std::path::PathBuf;

use sld::machine::Profile;

use super::{Failure, Shared};

/// A built-in profile by name (a client never names a profile file).
pub fn profile(name: &str) -> Result<Profile, Failure> {
    if !Profile::builtin_names().any(|n| n == name) {
        return Err(Failure::bad(format!("{name:?} is not a built-in machine")));
    }
    Profile::load(name).map_err(Failure::bad)
}

/// The stored drawing `id`.
pub fn stored(studio: &Shared, id: u64) -> Result<PathBuf, Failure> {
    studio
        .drawings
        .lock()
        .expect("drawings")
        .get(&id)
        .map(|s| s.path.clone())
        .ok_or_else(|| Failure::missing("drawing"))
}

/// Whether `port` may be opened: a port the system lists, the studio's simulator, or a
/// pseudo-terminal (`sld sim` in another terminal prints `/dev/pts/N`).
pub fn allowed_port(studio: &Shared, port: &str) -> bool {
    let pts = port
        .strip_prefix("/dev/pts/")
        .is_some_and(|n| !n.is_empty() && n.bytes().all(|b| b.is_ascii_digit()));
    let ours = studio
        .sim
        .lock()
        .expect("sim")
        .as_ref()
        .is_some_and(|s| s.path() == port);
    let listed = serialport::available_ports()
        .map(|ports| ports.iter().any(|p| p.port_name == port))
        .unwrap_or(false);
    pts || ours || listed
}

/// `--name value` pairs (and bare `--flag`s for true) from the page's options, refusing any
/// option not in `allowed`: no option that names a file can come from a client.
pub fn option_args(
    options: &serde_json::Map<String, serde_json::Value>,
    allowed: &[&str],
) -> Result<Vec<String>, Failure> {
    let mut out = Vec::new();
    for (key, value) in options {
        if !allowed.contains(&key.as_str()) {
            return Err(Failure::bad(format!(
                "option {key:?} is not one the studio sets"
            )));
        }
        let text = match value {
            serde_json::Value::Bool(true) => {
                out.push(format!("--{key}"));
                continue;
            }
            serde_json::Value::Bool(false) | serde_json::Value::Null => continue,
            serde_json::Value::Number(n) => n.to_string(),
            serde_json::Value::String(s) if s.trim().is_empty() => continue,
            serde_json::Value::String(s) => s.trim().to_string(),
            other => {
                return Err(Failure::bad(format!(
                    "option {key:?}: {other} is not a value"
                )));
            }
        };
        // One `--key=value` word: a value such as `-5` is then the option's, not a flag.
        out.push(format!("--{key}={text}"));
    }
    Ok(out)
}
