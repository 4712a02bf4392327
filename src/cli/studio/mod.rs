//! `sld studio [--port 8080] [--host ADDR] [--open]`: a local web app over the same code as the
//! command line. The page (compiled in, no CDN) only displays; every action is one of these
//! handlers, and each runs the command line's own code: a drawing is `sld generate`'s file, an
//! export is `sld export`'s bytes, a stream is `sld stream`'s driver and stop procedure.
//!
//! Safety: the server binds to 127.0.0.1 unless `--host` says otherwise (with a warning: the
//! page can fire a laser). Every request must name the server itself in `Host` (against DNS
//! rebinding) and, when it carries an `Origin`, come from the server's own page (against other
//! sites' requests in the same browser). Beyond loopback every request must also carry the
//! random token the studio printed (in the address, then as a cookie the page keeps), as
//! Jupyter does. Uploads are capped in bytes and in pixels (from the header, before
//! decoding); nothing a client sends is used as a path, and no message shows a server path;
//! one stream runs at a time, and it goes on (or stops by the stop procedure) whatever the
//! browser does, the page asking for its state when it comes back.

mod connection;
mod draw;
mod lookup;
mod machine;
mod send;

use std::collections::HashMap;
use std::convert::Infallible;
use std::net::{IpAddr, Ipv4Addr, SocketAddr};
use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, OnceLock};

use anyhow::Context as _;
use axum::Router;
use axum::extract::{DefaultBodyLimit, Request, State};
use axum::http::{HeaderMap, StatusCode, header};
use axum::middleware::{self, Next};
use axum::response::sse::Event as SseEvent;
use axum::response::{Html, IntoResponse, Response};
use axum::routing::{get, post};

/// The page, compiled into the binary.
const PAGE: &str = include_str!("studio.html");

/// Largest upload (an image), bytes.
const UPLOAD_LIMIT: usize = 20 * 1024 * 1024;

/// Largest JSON request, bytes.
const REQUEST_LIMIT: usize = 256 * 1024;

/// The name of the cookie that carries the token beyond loopback.
const TOKEN_COOKIE: &str = "sld_token";

/// The studio's temporary directory, for taking server paths out of messages.
static SCRATCH: OnceLock<String> = OnceLock::new();

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Port to serve on (0 picks a free one; the address is printed).
    #[arg(long, default_value_t = 8080)]
    port: u16,
    /// Address to serve on. Anything but loopback lets others on the network drive your machine.
    #[arg(long, default_value = "127.0.0.1")]
    host: IpAddr,
    /// Open the page in the default browser.
    #[arg(long)]
    open: bool,
}

/// What the server holds between requests. Files live in a private temporary directory under
/// names the server makes.
pub struct Studio {
    dir: tempfile::TempDir,
    /// The `Host` values the server answers to.
    hosts: Vec<String>,
    /// Required of every request when serving beyond loopback.
    token: Option<String>,
    next_id: AtomicU64,
    images: Mutex<HashMap<u64, draw::Image>>,
    draws: Mutex<HashMap<u64, Arc<draw::DrawJob>>>,
    drawings: Mutex<HashMap<u64, draw::Stored>>,
    connection: Mutex<Option<connection::Connection>>,
    send: send::Sender,
    /// The studio's own virtual controller, when started from the page.
    sim: Mutex<Option<sld::grbl::sim::Sim>>,
}

type Shared = Arc<Studio>;

impl Studio {
    fn new(hosts: Vec<String>, token: Option<String>) -> anyhow::Result<Studio> {
        let dir = tempfile::Builder::new()
            .prefix("sld-studio-")
            .tempdir()
            .context("cannot make the studio's temporary directory")?;
        let _ = SCRATCH.set(dir.path().display().to_string());
        Ok(Studio {
            dir,
            hosts,
            token,
            next_id: AtomicU64::new(1),
            images: Mutex::default(),
            draws: Mutex::default(),
            drawings: Mutex::default(),
            connection: Mutex::default(),
            send: send::Sender::default(),
            sim: Mutex::new(None),
        })
    }

    fn id(&self) -> u64 {
        self.next_id.fetch_add(1, Ordering::SeqCst)
    }

    /// A fresh directory of the server's own for one object's files.
    fn folder(&self, id: u64) -> anyhow::Result<PathBuf> {
        let path = self.dir.path().join(id.to_string());
        std::fs::create_dir_all(&path)
            .with_context(|| format!("{}: cannot create", path.display()))?;
        Ok(path)
    }
}

/// An error answer: a status and a message the page shows.
pub struct Failure(StatusCode, String);

impl Failure {
    fn bad(message: impl std::fmt::Display) -> Self {
        Failure(StatusCode::BAD_REQUEST, message.to_string())
    }

    fn missing(what: &str) -> Self {
        Failure(StatusCode::NOT_FOUND, format!("no such {what}"))
    }
}

impl From<anyhow::Error> for Failure {
    fn from(e: anyhow::Error) -> Self {
        Failure(StatusCode::UNPROCESSABLE_ENTITY, format!("{e:#}"))
    }
}

impl IntoResponse for Failure {
    fn into_response(self) -> Response {
        (
            self.0,
            axum::Json(serde_json::json!({ "error": without_paths(&self.1) })),
        )
            .into_response()
    }
}

/// `message` with the studio's own files named by their file names only: the page never sees
/// where the server keeps them.
fn without_paths(message: &str) -> String {
    let Some(dir) = SCRATCH.get() else {
        return message.to_string();
    };
    let mut out = String::with_capacity(message.len());
    let mut rest = message;
    while let Some(at) = rest.find(dir.as_str()) {
        out.push_str(&rest[..at]);
        let tail = &rest[at + dir.len()..];
        // `DIR/ID/name`: keep the name.
        let name_start = tail
            .strip_prefix('/')
            .and_then(|t| t.find('/').map(|i| i + 2))
            .unwrap_or(0);
        rest = &tail[name_start..];
    }
    out.push_str(rest);
    out
}

/// A command-line parse error as one sentence naming the option, without clap's usage text
/// or a number parser's wording.
fn clap_message(e: &clap::Error) -> String {
    use clap::error::{ContextKind, ContextValue};
    let text = |kind| match e.get(kind) {
        Some(ContextValue::String(s)) => Some(s.clone()),
        Some(ContextValue::Strings(v)) => Some(v.join(", ")),
        _ => None,
    };
    let option = text(ContextKind::InvalidArg)
        .map(|a| a.split_whitespace().next().unwrap_or(&a).to_string());
    let value = text(ContextKind::InvalidValue);
    let why = match e.kind() {
        clap::error::ErrorKind::InvalidValue | clap::error::ErrorKind::ValueValidation => {
            let rendered = e.to_string();
            let reason = rendered
                .lines()
                .next()
                .and_then(|l| l.rsplit_once("': "))
                .map(|(_, r)| r.trim().to_string())
                .unwrap_or_default();
            match reason.as_str() {
                "invalid digit found in string" | "number too large to fit in target type" => {
                    "expected a whole number of 0 or more".to_string()
                }
                "invalid float literal" => "expected a number".to_string(),
                "" => "not a value it takes".to_string(),
                other => other.to_string(),
            }
        }
        _ => e
            .to_string()
            .lines()
            .next()
            .unwrap_or("")
            .trim_start_matches("error: ")
            .to_string(),
    };
    match (option, value) {
        (Some(o), Some(v)) => format!("{o}: {v:?} is not valid: {why}"),
        (Some(o), None) => format!("{o}: {why}"),
        _ => why,
    }
}

/// One Server-Sent Event: its name and its data as JSON.
fn sse_event(kind: &'static str, data: &impl serde::Serialize) -> Result<SseEvent, Infallible> {
    Ok(SseEvent::default()
        .event(kind)
        .json_data(data)
        .expect("studio events serialize"))
}

/// Refuses requests that do not name this server (`Host`), that another site's page sent
/// (`Origin`), or, beyond loopback, that lack the token. The page's first request carries the
/// token in its address; the answer sets it as a cookie for every later one.
async fn guard(State(studio): State<Shared>, request: Request, next: Next) -> Response {
    if let Err(why) = check_origin(request.headers(), &studio.hosts) {
        return (StatusCode::FORBIDDEN, why).into_response();
    }
    let Some(token) = &studio.token else {
        return next.run(request).await;
    };
    let in_query = request.uri().query().is_some_and(|q| {
        q.split('&')
            .any(|pair| pair.strip_prefix("token=") == Some(token.as_str()))
    });
    let in_cookie = request
        .headers()
        .get_all(header::COOKIE)
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(';'))
        .any(|c| {
            c.trim()
                .strip_prefix(TOKEN_COOKIE)
                .and_then(|c| c.strip_prefix('='))
                == Some(token.as_str())
        });
    if !in_query && !in_cookie {
        return (
            StatusCode::FORBIDDEN,
            "this studio needs its token: open the address it printed",
        )
            .into_response();
    }
    let mut response = next.run(request).await;
    if in_query
        && let Ok(value) = header::HeaderValue::from_str(&format!(
            "{TOKEN_COOKIE}={token}; HttpOnly; SameSite=Strict; Path=/"
        ))
    {
        response.headers_mut().insert(header::SET_COOKIE, value);
    }
    response
}

fn check_origin(headers: &HeaderMap, hosts: &[String]) -> Result<(), String> {
    let host = headers
        .get(header::HOST)
        .and_then(|h| h.to_str().ok())
        .ok_or("no Host header")?;
    if !hosts.iter().any(|h| h.eq_ignore_ascii_case(host)) {
        return Err(format!("Host {host:?} is not this studio"));
    }
    if let Some(origin) = headers.get(header::ORIGIN) {
        let origin = origin.to_str().map_err(|_| "unreadable Origin")?;
        let own = hosts
            .iter()
            .any(|h| origin.eq_ignore_ascii_case(&format!("http://{h}")));
        if !own {
            return Err(format!("Origin {origin:?} is not this studio's page"));
        }
    }
    Ok(())
}

/// The `Host` values that name a server bound to `addr`, the one to print first: loopback's
/// names, or the address itself, or for an unspecified address (0.0.0.0, ::) every address
/// of this machine's interfaces.
fn own_hosts(addr: SocketAddr) -> Vec<String> {
    let port = addr.port();
    let name = |ip: IpAddr| match ip {
        IpAddr::V4(ip) => format!("{ip}:{port}"),
        IpAddr::V6(ip) => format!("[{ip}]:{port}"),
    };
    let loopback = [
        format!("127.0.0.1:{port}"),
        format!("localhost:{port}"),
        format!("[::1]:{port}"),
    ];
    let ip = addr.ip();
    if ip.is_loopback() {
        return loopback.to_vec();
    }
    if !ip.is_unspecified() {
        return vec![name(ip)];
    }
    let mut interfaces: Vec<IpAddr> = if_addrs::get_if_addrs()
        .map(|list| list.into_iter().map(|i| i.ip()).collect())
        .unwrap_or_default();
    // The first printed is an address others can reach: not loopback, IPv4 first.
    interfaces.retain(|i| !i.is_loopback() && (ip.is_ipv6() || i.is_ipv4()));
    interfaces.sort_by_key(|i| (i.is_ipv6(), *i));
    let mut hosts: Vec<String> = interfaces.into_iter().map(name).collect();
    hosts.extend(loopback);
    if ip == IpAddr::V4(Ipv4Addr::UNSPECIFIED) {
        hosts.retain(|h| !h.starts_with('['));
    }
    hosts
}

/// A random token of 128 bits, in hex.
fn new_token() -> anyhow::Result<String> {
    let mut bytes = [0u8; 16];
    getrandom::fill(&mut bytes).map_err(|e| anyhow::anyhow!("no random numbers: {e}"))?;
    Ok(bytes.iter().map(|b| format!("{b:02x}")).collect())
}

fn router(studio: Shared) -> Router {
    Router::new()
        .route("/", get(|| async { Html(PAGE) }))
        .route("/api/machines", get(machine::machines))
        .route("/api/threads", get(machine::threads))
        .route(
            "/api/images",
            post(draw::upload).layer(DefaultBodyLimit::disable()),
        )
        .route("/api/draw", post(draw::start))
        .route("/api/draw/{id}/events", get(draw::events))
        .route("/api/draw/{id}/cancel", post(draw::cancel))
        .route("/api/drawings/{id}", get(draw::download))
        .route("/api/view", post(machine::view))
        .route("/api/export", post(machine::export))
        .route("/api/drawings/{id}/curve", get(draw::curve))
        .route("/api/images/{id}", get(draw::image))
        .route("/api/ports", get(send::ports))
        .route("/api/sim", post(send::start_sim))
        .route("/api/connect", post(connection::connect))
        .route("/api/disconnect", post(connection::disconnect))
        .route("/api/connection", get(connection::status))
        .route("/api/connection/events", get(connection::events))
        .route("/api/console", post(connection::console))
        .route("/api/jog", post(connection::jog))
        .route("/api/jog/keep", post(connection::jog_keep))
        .route("/api/jog/cancel", post(connection::jog_cancel))
        .route("/api/home", post(connection::home))
        .route("/api/unlock", post(connection::unlock))
        .route("/api/origin", post(connection::origin))
        .route("/api/override", post(connection::set_override))
        .route("/api/job", post(send::plan))
        .route("/api/frame", post(send::start_frame))
        .route("/api/send", post(send::start).get(send::status))
        .route("/api/send/events", get(send::events))
        .route("/api/send/hold", post(send::hold))
        .route("/api/send/resume", post(send::resume))
        .route("/api/send/stop", post(send::stop))
        .layer(DefaultBodyLimit::max(REQUEST_LIMIT))
        .layer(middleware::from_fn_with_state(studio.clone(), guard))
        .with_state(studio)
}

pub fn run(ctx: &super::Context, args: Args) -> anyhow::Result<()> {
    let token = if args.host.is_loopback() {
        None
    } else {
        eprintln!(
            "sld: warning: serving on {} lets anyone who can reach it on the network and has \
             the address below (with its token) drive the machine and fire its laser; use the \
             default 127.0.0.1 unless you mean it",
            args.host
        );
        Some(new_token()?)
    };
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?;
    runtime.block_on(async move {
        let listener = tokio::net::TcpListener::bind((args.host, args.port))
            .await
            .with_context(|| format!("cannot listen on {}:{}", args.host, args.port))?;
        let addr = listener.local_addr()?;
        let studio = Arc::new(Studio::new(own_hosts(addr), token)?);
        let url = match &studio.token {
            Some(t) => format!("http://{}/?token={t}", studio.hosts[0]),
            None => format!("http://{}/", studio.hosts[0]),
        };
        println!("studio: {url}");
        if !ctx.quiet {
            println!(
                "studio: Ctrl-C to stop (a running job is stopped first: hold, reset, laser off)"
            );
        }
        use std::io::Write as _;
        std::io::stdout().flush()?;
        if args.open {
            open_browser(&url);
        }
        // Ctrl-C: the stop procedure on a running job, its report (with the line to resume
        // from) on the terminal, the port closed, and out — without waiting for open pages.
        let server = axum::serve(listener, router(studio.clone()));
        tokio::select! {
            served = server => served.context("the studio's server failed"),
            _ = tokio::signal::ctrl_c() => {
                eprintln!("sld: stopping: a running job gets feed hold, then soft reset");
                if let Some(report) = studio.send.stop_and_wait(&studio).await {
                    eprintln!("sld: {report}");
                }
                let connection = studio.connection.lock().expect("connection").take();
                if let Some(c) = connection {
                    let _ = tokio::task::spawn_blocking(move || c.session.close()).await;
                }
                Ok(())
            }
        }
    })
}

/// Best effort: the desktop's opener, if there is one.
fn open_browser(url: &str) {
    let opener = if cfg!(target_os = "macos") {
        "open"
    } else {
        "xdg-open"
    };
    if std::process::Command::new(opener).arg(url).spawn().is_err() {
        eprintln!("sld: cannot open a browser; go to {url}");
    }
}
