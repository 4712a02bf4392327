//! The virtual GRBL device on a pseudo-terminal: a host opens its path like any serial port
//! (`/dev/pts/N`) and talks to a [`Device`]. One thread reads the terminal and delivers bytes
//! at the configured baud rate (as a UART would: bytes beyond it wait on the wire); another
//! runs the device's clock, `time_scale` times faster than real time, and writes its answers.
//!
//! The simulator keeps its own handle on the terminal's slave side, so a host can close the
//! port and open it again (as a sender reconnecting does) without the device noticing; the
//! drop fault closes both sides, and the host sees the port vanish (EIO).

use std::io::{Read, Write};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread;
use std::time::{Duration, Instant};

use serialport::{SerialPort, TTYPort};

use super::device::{Device, DeviceConfig};

/// How the simulated link and clock run.
#[derive(Debug, Clone)]
pub struct SimOptions {
    pub device: DeviceConfig,
    /// Device seconds per real second (100 runs a 10-minute job in 6 s).
    pub time_scale: f64,
    /// Deliver bytes no faster than this baud rate (8N1); `None` delivers them at once.
    pub baud: Option<u32>,
}

/// A running simulator. Dropping it stops the threads and closes the terminal.
pub struct Sim {
    path: String,
    device: Arc<Mutex<Device>>,
    stop: Arc<AtomicBool>,
    threads: Vec<thread::JoinHandle<()>>,
}

/// How long the device keeps the link up after the drop fault, so that answers already sent
/// reach the host before the port goes.
const DROP_LINGER: Duration = Duration::from_millis(300);

impl Sim {
    /// Opens a pseudo-terminal and starts the device on it.
    pub fn start(options: SimOptions) -> std::io::Result<Sim> {
        let (master, slave) = TTYPort::pair().map_err(std::io::Error::other)?;
        let path = slave
            .name()
            .ok_or_else(|| std::io::Error::other("pseudo-terminal has no name"))?;
        let mut reader = master.try_clone_native().map_err(std::io::Error::other)?;
        reader
            .set_timeout(Duration::from_millis(20))
            .map_err(std::io::Error::other)?;
        let device = Arc::new(Mutex::new(Device::new(options.device.clone())));
        let stop = Arc::new(AtomicBool::new(false));
        let (tx, rx) = mpsc::channel::<Timed>();
        // The drop fault closes the link: the reader's copy of the terminal must go too.
        let hung_up = Arc::new(AtomicBool::new(false));
        let rx_thread = {
            let stop = stop.clone();
            let hung_up = hung_up.clone();
            let baud = options.baud;
            thread::spawn(move || {
                read_link(&mut reader, baud, &tx, &stop, &hung_up);
                drop(reader);
            })
        };
        let clock_thread = {
            let stop = stop.clone();
            let device = device.clone();
            let scale = options.time_scale;
            thread::spawn(move || run_clock(master, slave, &device, &rx, scale, &stop, &hung_up))
        };
        Ok(Sim {
            path,
            device,
            stop,
            threads: vec![rx_thread, clock_thread],
        })
    }

    /// The path a host opens.
    pub fn path(&self) -> &str {
        &self.path
    }

    /// The device, locked: its state and record.
    pub fn device(&self) -> MutexGuard<'_, Device> {
        self.device.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Waits (real time) until the device has nothing left to do and is not moving.
    pub fn wait_quiet(&self, timeout: Duration) -> bool {
        let end = Instant::now() + timeout;
        while Instant::now() < end {
            {
                let d = self.device();
                if d.is_quiet() && !d.moving() {
                    return true;
                }
            }
            thread::sleep(Duration::from_millis(5));
        }
        false
    }
}

impl Drop for Sim {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}

/// Bytes with the moment each one has crossed the wire.
type Timed = Vec<(Instant, u8)>;

/// Reads what the host sends as soon as it is written, and stamps each byte with when a UART
/// at `baud` would have delivered it: one byte time after the previous one, or after its own
/// arrival if the wire was idle. (Sleeping here instead would lose the sleep's overshoot on
/// every write and understate the link.)
fn read_link(
    port: &mut TTYPort,
    baud: Option<u32>,
    tx: &mpsc::Sender<Timed>,
    stop: &AtomicBool,
    hung_up: &AtomicBool,
) {
    let byte_time = baud.map_or(Duration::ZERO, |b| {
        Duration::from_secs_f64(10.0 / f64::from(b))
    });
    let mut wire_free = Instant::now();
    let mut buf = [0u8; 4096];
    while !stop.load(Ordering::SeqCst) && !hung_up.load(Ordering::SeqCst) {
        let n = match port.read(&mut buf) {
            Ok(0) => continue,
            Ok(n) => n,
            Err(e) if e.kind() == std::io::ErrorKind::TimedOut => continue,
            Err(_) => {
                // No host has the port open (EIO on the master): wait for one.
                thread::sleep(Duration::from_millis(5));
                continue;
            }
        };
        wire_free = wire_free.max(Instant::now());
        let timed = buf[..n]
            .iter()
            .map(|&b| {
                wire_free += byte_time;
                (wire_free, b)
            })
            .collect();
        if tx.send(timed).is_err() {
            return;
        }
    }
}

/// The device's main loop: feeds it bytes, advances its clock, writes its answers.
fn run_clock(
    master: TTYPort,
    slave: TTYPort,
    device: &Mutex<Device>,
    rx: &mpsc::Receiver<Timed>,
    scale: f64,
    stop: &AtomicBool,
    hung_up: &AtomicBool,
) {
    let mut link = Some((master, slave));
    let mut dropped_at: Option<Instant> = None;
    let mut last = Instant::now();
    let mut wire: std::collections::VecDeque<(Instant, u8)> = Default::default();
    while !stop.load(Ordering::SeqCst) {
        // Wake for new bytes, for the next byte due, or after a millisecond.
        let wait = wire.front().map_or(Duration::from_millis(1), |(due, _)| {
            due.saturating_duration_since(Instant::now())
                .min(Duration::from_millis(1))
        });
        if let Ok(bytes) = rx.recv_timeout(wait) {
            wire.extend(bytes);
        }
        while let Ok(bytes) = rx.try_recv() {
            wire.extend(bytes);
        }
        let now = Instant::now();
        let dt = (now - last).as_secs_f64() * scale;
        last = now;
        let out = {
            let mut d = device.lock().unwrap_or_else(|p| p.into_inner());
            while wire.front().is_some_and(|(due, _)| *due <= now) {
                let (_, b) = wire.pop_front().expect("a byte");
                d.receive(b);
            }
            d.step(dt);
            if d.link_down() && dropped_at.is_none() {
                dropped_at = Some(now);
            }
            d.take_output()
        };
        if let Some((master, _)) = link.as_mut().filter(|_| !out.is_empty()) {
            let _ = master.write_all(&out);
        }
        if dropped_at.is_some_and(|t| now - t > DROP_LINGER) {
            // Both ends close: the host's next read or write fails.
            link = None;
            hung_up.store(true, Ordering::SeqCst);
        }
    }
}
