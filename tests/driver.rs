//! The GRBL driver against the simulated controller over a real pseudo-terminal: the host
//! opens the device by its path, as it would a USB serial port.

use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::Duration;

use sld::grbl::device::{DeviceConfig, DeviceState, Faults};
use sld::grbl::job::Job;
use sld::grbl::link::Link;
use sld::grbl::sim::{Sim, SimOptions};
use sld::grbl::stream::{Driver, OnError, Protocol, StreamError, StreamOptions};
use sld::machine::Profile;
use tokio_serial::SerialPortBuilderExt;

fn profile() -> Profile {
    Profile::load("ortur-lm2-pro").unwrap()
}

fn sim(faults: Faults, time_scale: f64) -> Sim {
    let p = profile();
    Sim::start(SimOptions {
        device: DeviceConfig {
            settings: p.grbl.unwrap(),
            travel: p.bed.map(|b| [b.width_mm, b.height_mm]),
            faults,
        },
        time_scale,
        baud: None,
    })
    .unwrap()
}

/// A spiral of `n` short laser moves inside the bed.
fn spiral_gcode(n: usize) -> String {
    let mut s = String::from("G21 G90\nM4 S400\nG0 X200 Y200\nG1 F3000\n");
    for i in 0..n {
        let t = i as f64 * 0.05;
        let r = 5.0 + i as f64 * 0.015;
        s.push_str(&format!("X{:.3} Y{:.3}\n", 200.0 + r * t.cos(), 200.0 + r * t.sin()));
    }
    s.push_str("M5\nG0 X0 Y0\n");
    s
}

fn job(text: &str) -> Job {
    let p = profile();
    Job::from_gcode(text, Path::new("test.gcode"), &p.grbl.unwrap(), p.bed.as_ref()).unwrap()
}

fn options() -> StreamOptions {
    StreamOptions {
        timeout: Duration::from_secs(2),
        ..StreamOptions::default()
    }
}

async fn stream(
    sim: &Sim,
    job: &Job,
    options: StreamOptions,
    cancel: Arc<AtomicBool>,
) -> Result<sld::grbl::stream::Summary, StreamError> {
    let port = tokio_serial::new(sim.path(), 115_200)
        .open_native_async()
        .expect("open the pseudo-terminal by its path");
    let mut link = Link::new(port, Duration::from_secs(2));
    let mut driver = Driver::new(&mut link, options, cancel);
    let settings = profile().grbl.unwrap();
    driver.connect(&settings, job.uses_laser, &mut |_| {}).await?;
    driver.run(job, &mut |_| {}).await
}

fn sent_lines(job: &Job) -> Vec<String> {
    job.lines.iter().map(|l| l.text.clone()).collect()
}

#[tokio::test]
async fn ten_thousand_lines_run_once_each_in_order_without_overflow() {
    let sim = sim(Faults::default(), 500.0);
    let job = job(&spiral_gcode(10_000));
    let summary = stream(&sim, &job, options(), Arc::default()).await.unwrap();
    assert_eq!(summary.lines, job.lines.len());
    let d = sim.device();
    assert_eq!(d.record.accepted, sent_lines(&job));
    assert_eq!(d.record.overflow_bytes, 0);
    assert_eq!(d.state(), DeviceState::Idle);
    assert!(!d.laser_on());
}
