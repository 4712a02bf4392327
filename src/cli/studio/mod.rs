//! `sld studio [--port 8080] [--host ADDR] [--open]`: a local web app over the same code as the
//! command line. The page (compiled in, no CDN) only displays; every action is one of these
//! handlers, and each runs the command line's own code: a drawing is `sld generate`'s file, an
//! export is `sld export`'s bytes, a stream is `sld stream`'s driver and stop procedure.
//!
//! Safety: the server binds to 127.0.0.1 unless `--host` says otherwise (with a warning: the
//! page can fire a laser). Every request must name the server itself in `Host` (against DNS
//! rebinding) and, when it carries an `Origin`, come from the server's own page (against other
//! sites' requests in the same browser). Uploads are capped; nothing a client sends is used as
//! a path; one stream runs at a time, and it goes on (or stops by the stop procedure) whatever
//! the browser does, the page asking for its state when it comes back.

mod draw;
mod machine;
mod send;

use std::collections::HashMap;
use std::convert::Infallible;
use std::net::{IpAddr, Ipv4Addr, SocketAddr};
use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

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
    next_id: AtomicU64,
    images: Mutex<HashMap<u64, draw::Image>>,
    draws: Mutex<HashMap<u64, Arc<draw::DrawJob>>>,
    drawings: Mutex<HashMap<u64, draw::Stored>>,
    send: send::Sender,
}

type Shared = Arc<Studio>;

impl Studio {
    fn new(hosts: Vec<String>) -> anyhow::Result<Studio> {
        Ok(Studio {
            dir: tempfile::Builder::new()
                .prefix("sld-studio-")
                .tempdir()
                .context("cannot make the studio's temporary directory")?,
            hosts,
            next_id: AtomicU64::new(1),
            images: Mutex::default(),
            draws: Mutex::default(),
            drawings: Mutex::default(),
            send: send::Sender::default(),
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
        (self.0, axum::Json(serde_json::json!({ "error": self.1 }))).into_response()
    }
}

/// One Server-Sent Event: its name and its data as JSON.
fn sse_event(kind: &'static str, data: &impl serde::Serialize) -> Result<SseEvent, Infallible> {
    Ok(SseEvent::default()
        .event(kind)
        .json_data(data)
        .expect("studio events serialize"))
}

/// Refuses requests that do not name this server (`Host`) or that another site's page sent
/// (`Origin`).
async fn guard(State(studio): State<Shared>, request: Request, next: Next) -> Response {
    if let Err(why) = check_origin(request.headers(), &studio.hosts) {
        return (StatusCode::FORBIDDEN, why).into_response();
    }
    next.run(request).await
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

/// The `Host` values that name a server bound to `addr`.
fn own_hosts(addr: SocketAddr) -> Vec<String> {
    let port = addr.port();
    let mut hosts = match addr.ip() {
        ip if ip.is_loopback() => vec![
            format!("127.0.0.1:{port}"),
            format!("localhost:{port}"),
            format!("[::1]:{port}"),
        ],
        IpAddr::V4(ip) => vec![format!("{ip}:{port}")],
        IpAddr::V6(ip) => vec![format!("[{ip}]:{port}")],
    };
    if addr.ip() == IpAddr::V4(Ipv4Addr::UNSPECIFIED) {
        hosts.push(format!("127.0.0.1:{port}"));
        hosts.push(format!("localhost:{port}"));
    }
    hosts
}

fn router(studio: Shared) -> Router {
    Router::new()
        .route("/", get(|| async { Html(PAGE) }))
        .route("/api/machines", get(machine::machines))
        .route("/api/images", post(draw::upload))
        .route("/api/draw", post(draw::start))
        .route("/api/draw/{id}/events", get(draw::events))
        .route("/api/draw/{id}/cancel", post(draw::cancel))
        .route("/api/drawings/{id}", get(draw::download))
        .route("/api/drawings/{id}/path", get(draw::path))
        .route("/api/view", post(machine::view))
        .route("/api/export", post(machine::export))
        .route("/api/ports", get(send::ports))
        .route("/api/sim", post(send::start_sim))
        .route("/api/send", post(send::start).get(send::status))
        .route("/api/send/events", get(send::events))
        .route("/api/send/hold", post(send::hold))
        .route("/api/send/resume", post(send::resume))
        .route("/api/send/stop", post(send::stop))
        .layer(middleware::from_fn_with_state(studio.clone(), guard))
        .layer(DefaultBodyLimit::max(UPLOAD_LIMIT))
        .with_state(studio)
}

pub fn run(ctx: &super::Context, args: Args) -> anyhow::Result<()> {
    if !args.host.is_loopback() {
        eprintln!(
            "sld: warning: serving on {} lets anyone who can reach it on the network drive \
             the machine (and fire its laser); use the default 127.0.0.1 unless you mean it",
            args.host
        );
    }
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?;
    runtime.block_on(async move {
        let listener = tokio::net::TcpListener::bind((args.host, args.port))
            .await
            .with_context(|| format!("cannot listen on {}:{}", args.host, args.port))?;
        let addr = listener.local_addr()?;
        let studio = Arc::new(Studio::new(own_hosts(addr))?);
        let url = format!("http://{}/", studio.hosts[0]);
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
        let shutdown = {
            let studio = studio.clone();
            async move {
                let _ = tokio::signal::ctrl_c().await;
                studio.send.stop_and_wait().await;
            }
        };
        axum::serve(listener, router(studio))
            .with_graceful_shutdown(shutdown)
            .await
            .context("the studio's server failed")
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
