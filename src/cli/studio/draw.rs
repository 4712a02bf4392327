//! Draw: an uploaded image (or a letter) through `sld generate`'s own code, its progress as
//! Server-Sent Events (the curve as it optimizes, up to 10 frames a second), cancelable; the
//! result is the file `sld generate` writes with the same options.

use std::ops::ControlFlow;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use axum::Json;
use axum::body::Bytes;
use axum::extract::{Path, Query, State};
use axum::http::{StatusCode, header};
use axum::response::IntoResponse;
use axum::response::sse::{KeepAlive, Sse};
use clap::Parser as _;
use serde::{Deserialize, Serialize};
use sld::generate::{Event, GenerateError};
use tokio::sync::watch;
use tokio_stream::StreamExt as _;
use tokio_stream::wrappers::WatchStream;

use super::lookup::{option_args, stored};
use super::{Failure, Shared, sse_event};

/// Knobs of `sld generate` the page may set, by their command-line names.
const KNOBS: [&str; 19] = [
    "init",
    "detail",
    "subject",
    "subject-box",
    "bending",
    "seed",
    "points",
    "steps",
    "repulsion",
    "shortening",
    "sparsity",
    "guidance",
    "varying-width",
    "fixed-ends",
    "horizontal-ends",
    "for",
    "width-mm",
    "style",
    "satin-width-mm",
];

/// Points of the curve sent in each frame.
const FRAME_SAMPLES: usize = 400;
/// At most this many frames a second.
const FRAME_INTERVAL: Duration = Duration::from_millis(100);

/// An uploaded image, under a name the server made.
pub struct Image {
    path: PathBuf,
}

/// A finished drawing: the `.sld.json` file `sld generate` wrote, and the upload it was drawn
/// from (none for a letter).
pub struct Stored {
    pub path: PathBuf,
    pub image: Option<u64>,
}

/// A generation running (or finished) in the background.
pub struct DrawJob {
    cancel: AtomicBool,
    frames: watch::Sender<Frame>,
}

/// One progress event: the stage or step, the loss terms, and the curve (canvas pixels).
#[derive(Debug, Clone, Default, Serialize)]
pub struct Frame {
    /// `stage`, `step`, `done`, `cancelled` or `error`.
    kind: &'static str,
    message: String,
    step: usize,
    steps: usize,
    points: usize,
    terms: Vec<(String, f64)>,
    path: Vec<[f32; 2]>,
    /// The drawing, once done.
    drawing: Option<u64>,
}

impl Frame {
    fn is_final(&self) -> bool {
        matches!(self.kind, "done" | "cancelled" | "error")
    }
}

#[derive(Deserialize)]
pub struct UploadQuery {
    /// The file's name on the user's machine: only its stem is kept, as a label.
    name: Option<String>,
}

/// A label made only of safe characters (the client's file name never becomes a path).
pub fn label(name: Option<&str>) -> String {
    let stem = name
        .and_then(|n| n.rsplit(['/', '\\']).next())
        .map(|n| n.split('.').next().unwrap_or(n))
        .unwrap_or("");
    let clean: String = stem
        .chars()
        .filter(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_'))
        .take(40)
        .collect();
    if clean.is_empty() {
        "drawing".into()
    } else {
        clean
    }
}

/// `POST /api/images?name=FILE` with the image as the body: refused over the byte limit (as
/// it arrives) and over the pixel limit (from its header, before anything is decoded).
pub async fn upload(
    State(studio): State<Shared>,
    Query(q): Query<UploadQuery>,
    request: axum::extract::Request,
) -> Result<Json<serde_json::Value>, Failure> {
    let too_big = || {
        Failure(
            StatusCode::PAYLOAD_TOO_LARGE,
            format!(
                "the file is over the {} MB the studio takes: make it smaller (the drawing \
                 needs no more than about 2000 pixels across)",
                super::UPLOAD_LIMIT / (1024 * 1024)
            ),
        )
    };
    let declared = request
        .headers()
        .get(header::CONTENT_LENGTH)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.parse::<usize>().ok());
    if declared.is_some_and(|n| n > super::UPLOAD_LIMIT) {
        // Read what was sent (without keeping it), up to a bound, so that the client is
        // still listening for the answer when it comes.
        let mut stream = request.into_body().into_data_stream();
        let mut drained = 0;
        while drained <= 4 * super::UPLOAD_LIMIT
            && let Some(Ok(chunk)) = stream.next().await
        {
            drained += chunk.len();
        }
        return Err(too_big());
    }
    let body: Bytes = axum::body::to_bytes(request.into_body(), super::UPLOAD_LIMIT)
        .await
        .map_err(|_| too_big())?;
    let format = image::guess_format(&body)
        .map_err(|_| Failure::bad("not an image sld reads (PNG, JPEG, GIF, BMP)"))?;
    let ext = match format {
        image::ImageFormat::Png => "png",
        image::ImageFormat::Jpeg => "jpg",
        image::ImageFormat::Gif => "gif",
        image::ImageFormat::Bmp => "bmp",
        _ => return Err(Failure::bad("not an image sld reads (PNG, JPEG, GIF, BMP)")),
    };
    let (w, h) = image::ImageReader::with_format(std::io::Cursor::new(&body), format)
        .into_dimensions()
        .map_err(|e| Failure::bad(format!("the image cannot be read: {e}")))?;
    sld::generate::target::check_image_size(w, h)
        .map_err(|why| Failure(StatusCode::PAYLOAD_TOO_LARGE, why))?;
    let id = studio.id();
    let path = studio
        .folder(id)?
        .join(format!("{}.{ext}", label(q.name.as_deref())));
    sld::atomic::write(&path, &body).map_err(|e| Failure::from(anyhow::anyhow!("{e}")))?;
    studio
        .images
        .lock()
        .expect("images")
        .insert(id, Image { path });
    Ok(Json(serde_json::json!({ "image": id })))
}

#[derive(Deserialize)]
pub struct DrawRequest {
    image: Option<u64>,
    text: Option<String>,
    #[serde(default)]
    options: serde_json::Map<String, serde_json::Value>,
}

#[derive(clap::Parser)]
#[command(no_binary_name = true)]
struct GenerateLine {
    #[command(flatten)]
    args: crate::cli::generate::Args,
}

/// `POST /api/draw`: starts a generation; answers its id at once.
pub async fn start(
    State(studio): State<Shared>,
    Json(request): Json<DrawRequest>,
) -> Result<Json<serde_json::Value>, Failure> {
    let id = studio.id();
    let folder = studio.folder(id)?;
    let mut argv: Vec<String> = Vec::new();
    let name = match (&request.image, &request.text) {
        (Some(image), None) => {
            let images = studio.images.lock().expect("images");
            let image = images.get(image).ok_or_else(|| Failure::missing("image"))?;
            argv.push(image.path.display().to_string());
            label(image.path.file_name().and_then(|n| n.to_str()))
        }
        (None, Some(text)) if !text.trim().is_empty() => {
            argv.extend(["--text".to_string(), text.clone()]);
            label(Some(text))
        }
        _ => return Err(Failure::bad("give an image or a letter")),
    };
    let output = folder.join(format!("{name}.sld.json"));
    argv.extend(["--output".to_string(), output.display().to_string()]);
    // `--for` takes a profile file too: only a built-in machine's name comes from a client.
    if let Some(machine) = request.options.get("for").and_then(|v| v.as_str()) {
        super::lookup::profile(machine)?;
    }
    argv.extend(option_args(&request.options, &KNOBS)?);
    let line =
        GenerateLine::try_parse_from(&argv).map_err(|e| Failure::bad(super::clap_message(&e)))?;
    let (frames, _) = watch::channel(Frame {
        kind: "stage",
        message: "starting".into(),
        ..Frame::default()
    });
    let job = Arc::new(DrawJob {
        cancel: AtomicBool::new(false),
        frames,
    });
    studio.draws.lock().expect("draws").insert(id, job.clone());
    let studio = studio.clone();
    let image = request.image;
    tokio::task::spawn_blocking(move || {
        let last = match run(&line.args, &job) {
            Ok(curve) => {
                let drawing = studio.id();
                let path = line.args.output().to_path_buf();
                studio
                    .drawings
                    .lock()
                    .expect("drawings")
                    .insert(drawing, Stored { path, image });
                // The drawing as written: after the last step its spare points were removed.
                Frame {
                    kind: "done",
                    drawing: Some(drawing),
                    points: curve.len(),
                    path: frame_path(&curve),
                    ..job.frames.borrow().clone()
                }
            }
            Err(e) if matches!(e.downcast_ref(), Some(GenerateError::Cancelled)) => Frame {
                kind: "cancelled",
                message: "cancelled".into(),
                ..job.frames.borrow().clone()
            },
            Err(e) => Frame {
                kind: "error",
                message: super::without_paths(&format!("{e:#}")),
                ..Frame::default()
            },
        };
        job.frames.send_replace(last);
    });
    Ok(Json(serde_json::json!({ "job": id })))
}

/// The curve as a frame carries it.
fn frame_path(curve: &sld::curve::Urbs) -> Vec<[f32; 2]> {
    curve
        .sample(FRAME_SAMPLES)
        .iter()
        .map(|p| [p.x as f32, p.y as f32])
        .collect()
}

/// Runs `sld generate`'s code, publishing frames; returns the drawing's curve (canvas px).
fn run(args: &crate::cli::generate::Args, job: &DrawJob) -> anyhow::Result<sld::curve::Urbs> {
    let mut last = Instant::now() - FRAME_INTERVAL;
    let generated = crate::cli::generate::write(args, |event| {
        if job.cancel.load(Ordering::SeqCst) {
            return ControlFlow::Break(());
        }
        match event {
            Event::Stage(stage) => {
                job.frames.send_replace(Frame {
                    kind: "stage",
                    message: format!("{stage:?}"),
                    ..Frame::default()
                });
            }
            Event::Step(report, curve) => {
                let last_step = report.step + 1 == report.steps;
                if last.elapsed() >= FRAME_INTERVAL || last_step {
                    last = Instant::now();
                    job.frames.send_replace(Frame {
                        kind: "step",
                        message: String::new(),
                        step: report.step + 1,
                        steps: report.steps,
                        points: report.points,
                        terms: report
                            .terms
                            .iter()
                            .map(|(n, v)| (n.to_string(), *v))
                            .collect(),
                        path: frame_path(curve),
                        drawing: None,
                    });
                }
            }
        }
        ControlFlow::Continue(())
    })?;
    Ok(generated.drawing.curve)
}

fn job(studio: &Shared, id: u64) -> Result<Arc<DrawJob>, Failure> {
    studio
        .draws
        .lock()
        .expect("draws")
        .get(&id)
        .cloned()
        .ok_or_else(|| Failure::missing("drawing job"))
}

/// `GET /api/draw/{id}/events`: the job's frames, the latest first, until its final one.
pub async fn events(
    State(studio): State<Shared>,
    Path(id): Path<u64>,
) -> Result<impl IntoResponse, Failure> {
    let job = job(&studio, id)?;
    let mut ended = false;
    let stream = WatchStream::new(job.frames.subscribe())
        .take_while(move |frame| {
            let go = !ended;
            ended |= frame.is_final();
            go
        })
        .map(|frame| sse_event(frame.kind, &frame));
    Ok(Sse::new(stream).keep_alive(KeepAlive::default()))
}

/// `POST /api/draw/{id}/cancel`.
pub async fn cancel(
    State(studio): State<Shared>,
    Path(id): Path<u64>,
) -> Result<Json<serde_json::Value>, Failure> {
    job(&studio, id)?.cancel.store(true, Ordering::SeqCst);
    Ok(Json(serde_json::json!({ "cancelling": id })))
}

/// `GET /api/drawings/{id}/curve`: the drawing as its real curve, the SVG path of its cubic
/// Béziers in the source image's pixel frame (what `sld export --format svg` writes), with
/// the frame's size and the image it was drawn from.
pub async fn curve(
    State(studio): State<Shared>,
    Path(id): Path<u64>,
) -> Result<Json<serde_json::Value>, Failure> {
    let image = studio
        .drawings
        .lock()
        .expect("drawings")
        .get(&id)
        .map(|s| s.image)
        .ok_or_else(|| Failure::missing("drawing"))?;
    let drawing = sld::drawing::Drawing::read(&stored(&studio, id)?)
        .map_err(|e| Failure::from(anyhow::anyhow!("{e}")))?;
    let path = sld::drawing::svg::source_path(&drawing, 0.05);
    Ok(Json(serde_json::json!({
        "d": path.to_svg(),
        "width": drawing.source.width,
        "height": drawing.source.height,
        "stroke_px": drawing.stroke_width_px * drawing.source.scale,
        "filled": drawing.curve.widths().is_some(),
        "image": image,
    })))
}

/// `GET /api/images/{id}`: an uploaded image, for the page's underlay.
pub async fn image(
    State(studio): State<Shared>,
    Path(id): Path<u64>,
) -> Result<impl IntoResponse, Failure> {
    let path = studio
        .images
        .lock()
        .expect("images")
        .get(&id)
        .map(|i| i.path.clone())
        .ok_or_else(|| Failure::missing("image"))?;
    let bytes = std::fs::read(&path).map_err(|e| Failure::from(anyhow::anyhow!("{e}")))?;
    let kind = match path.extension().and_then(|e| e.to_str()) {
        Some("png") => "image/png",
        Some("jpg") => "image/jpeg",
        Some("gif") => "image/gif",
        _ => "image/bmp",
    };
    Ok(([(header::CONTENT_TYPE, kind)], bytes))
}

/// `GET /api/drawings/{id}`: the `.sld.json` file, byte for byte.
pub async fn download(
    State(studio): State<Shared>,
    Path(id): Path<u64>,
) -> Result<impl IntoResponse, Failure> {
    let path = stored(&studio, id)?;
    let bytes = std::fs::read(&path).map_err(|e| Failure::from(anyhow::anyhow!("{e}")))?;
    let name = path.file_name().map_or("drawing.sld.json".into(), |n| {
        n.to_string_lossy().into_owned()
    });
    Ok((
        [
            (header::CONTENT_TYPE, "application/json".to_string()),
            (
                header::CONTENT_DISPOSITION,
                format!("attachment; filename=\"{name}\""),
            ),
        ],
        bytes,
    ))
}
