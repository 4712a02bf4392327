//! The serial link to a controller: lines in (read by a task of their own, so that waiting for
//! one never loses half a line), lines and realtime bytes out, each write under a timeout.

use std::time::Duration;

use tokio::io::{AsyncBufReadExt, AsyncRead, AsyncWrite, AsyncWriteExt, BufReader};
use tokio::sync::mpsc;

/// What the reader task hands on.
#[derive(Debug)]
pub enum Incoming {
    Line(String),
    /// The port closed or failed; no more lines will come.
    Closed(String),
}

/// Both directions of an open port.
pub struct Link {
    writer: Box<dyn AsyncWrite + Unpin + Send>,
    incoming: mpsc::UnboundedReceiver<Incoming>,
    /// Why the port closed, once it has.
    pub closed: Option<String>,
    write_timeout: Duration,
}

impl Link {
    /// Splits `port` and starts its reader task (needs a tokio runtime).
    pub fn new<P>(port: P, write_timeout: Duration) -> Link
    where
        P: AsyncRead + AsyncWrite + Send + 'static,
    {
        let (read, writer) = tokio::io::split(port);
        let (tx, incoming) = mpsc::unbounded_channel();
        tokio::spawn(async move {
            let mut reader = BufReader::new(read);
            let mut buf = Vec::new();
            loop {
                buf.clear();
                match reader.read_until(b'\n', &mut buf).await {
                    Ok(0) => {
                        let _ = tx.send(Incoming::Closed("the port closed (end of file)".into()));
                        return;
                    }
                    Ok(_) => {
                        let line = String::from_utf8_lossy(&buf);
                        let line = line.trim_matches(['\r', '\n']);
                        if !line.is_empty() && tx.send(Incoming::Line(line.to_string())).is_err() {
                            return;
                        }
                    }
                    Err(e) => {
                        let _ = tx.send(Incoming::Closed(format!("the port failed: {e}")));
                        return;
                    }
                }
            }
        });
        Link {
            writer: Box::new(writer),
            incoming,
            closed: None,
            write_timeout,
        }
    }

    /// Writes bytes; a port that takes longer than the write timeout counts as gone.
    pub async fn write(&mut self, bytes: &[u8]) -> Result<(), String> {
        if let Some(why) = &self.closed {
            return Err(why.clone());
        }
        let result = tokio::time::timeout(self.write_timeout, async {
            self.writer.write_all(bytes).await?;
            self.writer.flush().await
        })
        .await;
        let why = match result {
            Ok(Ok(())) => return Ok(()),
            Ok(Err(e)) => format!("writing to the port failed: {e}"),
            Err(_) => format!(
                "the port took no data for {:.1} s",
                self.write_timeout.as_secs_f64()
            ),
        };
        self.closed = Some(why.clone());
        Err(why)
    }

    /// Sends one line, `\n` only (a `\r\n` would get two answers).
    pub async fn send_line(&mut self, text: &str) -> Result<(), String> {
        let mut bytes = Vec::with_capacity(text.len() + 1);
        bytes.extend_from_slice(text.as_bytes());
        bytes.push(b'\n');
        self.write(&bytes).await
    }

    /// The next line from the controller, waiting at most `wait`; `Ok(None)` on timeout.
    pub async fn next_line(&mut self, wait: Duration) -> Result<Option<String>, String> {
        if let Some(why) = &self.closed {
            return Err(why.clone());
        }
        match tokio::time::timeout(wait, self.incoming.recv()).await {
            Err(_) => Ok(None),
            Ok(Some(Incoming::Line(l))) => Ok(Some(l)),
            Ok(Some(Incoming::Closed(why))) => {
                self.closed = Some(why.clone());
                Err(why)
            }
            Ok(None) => {
                let why = "the port's reader stopped".to_string();
                self.closed = Some(why.clone());
                Err(why)
            }
        }
    }
}
