//! Every line GRBL 1.1 sends, parsed with nom: `ok`, `error:N` and `ALARM:N` with their
//! meanings, the startup banner, status reports with all their fields (unknown ones kept, not
//! rejected), bracketed messages and `$n=value` settings. `ok` matches the whole line only,
//! never a substring (the most reported sender bug).

use nom::IResult;
use nom::Parser;
use nom::bytes::complete::{tag, take_while, take_while1};
use nom::character::complete::char;
use nom::combinator::{all_consuming, map_res, opt, recognize};
use nom::multi::separated_list1;
use nom::sequence::preceded;

/// One line from the controller.
#[derive(Debug, Clone, PartialEq)]
pub enum Response {
    Ok,
    Error(u8),
    Alarm(u8),
    /// `Grbl 1.1h ['$' for help]`: the controller (re)started.
    Banner {
        version: String,
    },
    Status(Status),
    /// `[MSG:…]`, `[GC:…]`, `[VER:…]`, `[OPT:…]`, `[HLP:…]`, `[PRB:…]`, … with its tag.
    Message {
        kind: String,
        text: String,
    },
    /// `$110=500.000`.
    Setting {
        number: u32,
        value: f64,
    },
    /// Anything else (startup-block echoes such as `>G54:ok`, noise): kept for the log.
    Other(String),
}

/// Machine states of a status report.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum State {
    Idle,
    Run,
    /// `Hold:0` complete, `Hold:1` still decelerating.
    Hold(u8),
    Jog,
    Alarm,
    Door(u8),
    Check,
    Home,
    Sleep,
}

/// A `<…>` status report. Fields GRBL omits stay `None`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Status {
    pub state: Option<State>,
    pub machine_position: Option<[f64; 3]>,
    pub work_position: Option<[f64; 3]>,
    /// `Bf:` planner blocks and RX bytes available.
    pub buffer: Option<(u32, u32)>,
    pub line: Option<u32>,
    /// `FS:` feed and spindle speed, or `F:` feed alone.
    pub feed: Option<f64>,
    pub spindle: Option<f64>,
    pub pins: Option<String>,
    pub work_offset: Option<[f64; 3]>,
    /// `Ov:` feed, rapid and spindle overrides, percent.
    pub overrides: Option<[u32; 3]>,
    /// `A:` accessory state letters (S, C spindle; F, M coolant).
    pub accessories: Option<String>,
    /// Fields this parser does not know, as `(name, value)`.
    pub unknown: Vec<(String, String)>,
}

fn number(input: &str) -> IResult<&str, f64> {
    map_res(
        recognize((
            opt(char('-')),
            take_while(|c: char| c.is_ascii_digit()),
            opt((char('.'), take_while(|c: char| c.is_ascii_digit()))),
        )),
        |s: &str| s.parse::<f64>(),
    )
    .parse(input)
}

fn code(input: &str) -> IResult<&str, u8> {
    map_res(take_while1(|c: char| c.is_ascii_digit()), |s: &str| {
        s.parse::<u8>()
    })
    .parse(input)
}

fn triple(value: &str) -> Option<[f64; 3]> {
    let v: Vec<f64> = value
        .split(',')
        .map(|s| s.parse().ok())
        .collect::<Option<_>>()?;
    // GRBL reports 3 axes; builds with more send more, of which the first three are X Y Z.
    (v.len() >= 3).then(|| [v[0], v[1], v[2]])
}

fn state(s: &str) -> Option<State> {
    let (name, sub) = s
        .split_once(':')
        .map_or((s, None), |(a, b)| (a, b.parse().ok()));
    Some(match name {
        "Idle" => State::Idle,
        "Run" => State::Run,
        "Hold" => State::Hold(sub.unwrap_or(0)),
        "Jog" => State::Jog,
        "Alarm" => State::Alarm,
        "Door" => State::Door(sub.unwrap_or(0)),
        "Check" => State::Check,
        "Home" => State::Home,
        "Sleep" => State::Sleep,
        _ => return None,
    })
}

fn status(input: &str) -> IResult<&str, Status> {
    let (rest, fields) = preceded(
        char('<'),
        separated_list1(char('|'), take_while1(|c: char| c != '|' && c != '>')),
    )
    .parse(input)?;
    let (rest, _) = char('>').parse(rest)?;
    let mut s = Status {
        state: state(fields[0]),
        ..Status::default()
    };
    if s.state.is_none() {
        s.unknown.push(("state".into(), fields[0].into()));
    }
    for f in &fields[1..] {
        let (name, value) = f.split_once(':').unwrap_or((f, ""));
        let known = match name {
            "MPos" => triple(value).map(|v| s.machine_position = Some(v)),
            "WPos" => triple(value).map(|v| s.work_position = Some(v)),
            "WCO" => triple(value).map(|v| s.work_offset = Some(v)),
            "Bf" => value
                .split_once(',')
                .and_then(|(a, b)| Some((a.parse().ok()?, b.parse().ok()?)))
                .map(|v| s.buffer = Some(v)),
            "Ln" => value.parse().ok().map(|v| s.line = Some(v)),
            "FS" => value
                .split_once(',')
                .and_then(|(a, b)| Some((a.parse().ok()?, b.parse().ok()?)))
                .map(|(f, sp)| {
                    s.feed = Some(f);
                    s.spindle = Some(sp);
                }),
            "F" => value.parse().ok().map(|v| s.feed = Some(v)),
            "Pn" => {
                s.pins = Some(value.to_string());
                Some(())
            }
            "Ov" => {
                let v: Option<Vec<u32>> = value.split(',').map(|x| x.parse().ok()).collect();
                v.filter(|v| v.len() == 3)
                    .map(|v| s.overrides = Some([v[0], v[1], v[2]]))
            }
            "A" => {
                s.accessories = Some(value.to_string());
                Some(())
            }
            _ => None,
        };
        if known.is_none() {
            s.unknown.push((name.to_string(), value.to_string()));
        }
    }
    Ok((rest, s))
}

/// Parses one line (without its line ending).
pub fn parse_response(line: &str) -> Response {
    let line = line.trim_end_matches(['\r', '\n']);
    if line == "ok" {
        return Response::Ok;
    }
    if let Ok((_, c)) = all_consuming(preceded(tag("error:"), code)).parse(line) {
        return Response::Error(c);
    }
    if let Ok((_, c)) = all_consuming(preceded(tag("ALARM:"), code)).parse(line) {
        return Response::Alarm(c);
    }
    if let Ok((_, s)) = all_consuming(status).parse(line) {
        return Response::Status(s);
    }
    if let Some(rest) = line.strip_prefix("Grbl ") {
        let version = rest.split_whitespace().next().unwrap_or("").to_string();
        return Response::Banner { version };
    }
    if let Some(inner) = line.strip_prefix('[').and_then(|l| l.strip_suffix(']')) {
        let (kind, text) = inner.split_once(':').unwrap_or((inner, ""));
        return Response::Message {
            kind: kind.to_string(),
            text: text.to_string(),
        };
    }
    let setting = (
        preceded(
            char('$'),
            map_res(take_while1(|c: char| c.is_ascii_digit()), str::parse),
        ),
        preceded(char('='), number),
    );
    if let Ok((_, (number, value))) = all_consuming(setting).parse(line) {
        return Response::Setting { number, value };
    }
    Response::Other(line.to_string())
}

/// What `error:N` means (GRBL 1.1).
pub fn error_meaning(code: u8) -> &'static str {
    match code {
        1 => "expected command letter",
        2 => "bad number format",
        3 => "invalid $ statement",
        4 => "negative value",
        5 => "homing not enabled",
        6 => "step pulse under 3 µs",
        7 => "EEPROM read failed, defaults restored",
        8 => "$ command only when idle",
        9 => "G-code locked out during alarm or jog",
        10 => "soft limits need homing",
        11 => "line overflow (over 80 characters)",
        12 => "step rate over 30 kHz",
        13 => "safety door open",
        14 => "line length exceeded (EEPROM)",
        15 => "jog travel exceeded",
        16 => "invalid jog command",
        17 => "laser mode needs PWM output",
        20 => "unsupported or invalid G-code command",
        21 => "modal group violation",
        22 => "undefined feed rate",
        23 => "integer value required",
        24 => "two G-code commands that both need axis words",
        25 => "repeated word in block",
        26 => "no axis words where required",
        27 => "invalid line number",
        28 => "missing P or L value",
        29 => "unsupported work coordinate system",
        30 => "G53 needs G0 or G1",
        31 => "axis words with G80",
        32 => "arc without axis words in its plane",
        33 => "invalid motion target",
        34 => "arc radius error",
        35 => "arc needs I, J or K in its plane",
        36 => "unused words in block",
        37 => "G43.1 offset not on the tool axis",
        38 => "tool number too large",
        _ => "unknown error",
    }
}

/// What `ALARM:N` means (GRBL 1.1).
pub fn alarm_meaning(code: u8) -> &'static str {
    match code {
        1 => "hard limit triggered: position lost, re-home",
        2 => "soft limit: the target is outside the machine's travel",
        3 => "reset while in motion: position lost, re-home",
        4 => "probe not in its expected initial state",
        5 => "probe did not make contact",
        6 => "homing reset",
        7 => "safety door opened during homing",
        8 => "homing pull-off failed to clear the switch",
        9 => "homing switch not found",
        10 => "homing second switch not found",
        _ => "unknown alarm",
    }
}
