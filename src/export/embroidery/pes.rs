//! Brother PES version 1 with its PEC block. Brother machines read only the PEC part (header
//! with label and palette indices, the stitch block, 48 × 38 icons); PE-Design also reads the
//! PES part (one `CEmbOne` object with one `CSewSeg` stitch segment).

use super::{Command, Pattern, Record};

/// Icon size (pixels) and bytes per row.
const ICON_W: usize = 48;
const ICON_H: usize = 38;
const ICON_ROW: usize = ICON_W / 8;
const ICON_BYTES: usize = ICON_ROW * ICON_H;
/// The PEC header is 512 bytes before its stitch block.
const PEC_HEADER: usize = 512;
/// The largest offset a PEC long form holds (12-bit two's complement), 0.1 mm.
const PEC_LONG_MAX: i32 = 2047;

fn u16le(out: &mut Vec<u8>, v: u16) {
    out.extend_from_slice(&v.to_le_bytes());
}

fn i16le(out: &mut Vec<u8>, v: i32) {
    out.extend_from_slice(&(v as i16).to_le_bytes());
}

fn f32le(out: &mut Vec<u8>, v: f32) {
    out.extend_from_slice(&v.to_le_bytes());
}

fn string16(out: &mut Vec<u8>, s: &str) {
    u16le(out, s.len() as u16);
    out.extend_from_slice(s.as_bytes());
}

/// Why a design (its first record at the origin) cannot be written as PES.
fn check(p: &Pattern) -> Result<(), String> {
    let (min_x, min_y, max_x, max_y) = p.extents();
    if -min_x > PEC_LONG_MAX || -min_y > PEC_LONG_MAX {
        return Err(format!(
            "PES: the start is {:.1} mm right of or {:.1} mm below the design's top-left; \
             PEC allows at most 204.7 mm",
            f64::from(-min_x) / 10.0,
            f64::from(-min_y) / 10.0
        ));
    }
    if max_x - min_x > 0xFFFF || max_y - min_y > 0xFFFF {
        return Err("PES: the design is too large".into());
    }
    Ok(())
}

/// PES versions sld writes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Version {
    /// `#PES0001`: the most widely read.
    V1,
    /// `#PES0060`: PE-Design 6's header with the design's metadata and its thread list.
    V6,
}

fn string8(out: &mut Vec<u8>, s: &str) {
    let s = &s.as_bytes()[..s.len().min(255)];
    out.push(s.len() as u8);
    out.extend_from_slice(s);
}

/// Version 6's header after the PEC offset: page and grid settings as PE-Design writes them,
/// an identity transform, and the thread list.
fn header_v6(out: &mut Vec<u8>, large: bool, label: &str, thread: u8) {
    u16le(out, u16::from(large));
    out.extend_from_slice(b"02");
    string8(out, label); // name
    for _ in 0..4 {
        string8(out, ""); // category, author, keywords, comments
    }
    // Optimize hoop change, custom page, hoop w/h, existing area, design w/h, page section
    // w/h, p6, background and foreground colours, grid, axes, snap, interval, p9, optimize
    // entry/exit points.
    for v in [
        0, 0, 100, 100, 0, 200, 200, 100, 100, 100, 7, 19, 1, 1, 0, 100, 1, 0,
    ] {
        u16le(out, v);
    }
    out.push(0); // no "from image" file name
    for v in [1.0, 0.0, 0.0, 1.0, 0.0, 0.0] {
        f32le(out, v);
    }
    for _ in 0..3 {
        u16le(out, 0); // fill patterns, motifs, feather patterns
    }
    u16le(out, 1); // one thread
    let [r, g, b] = super::palette::rgb(thread);
    string8(out, &thread.to_string());
    out.extend_from_slice(&[r, g, b, 0]);
    out.extend_from_slice(&0x0Au32.to_le_bytes());
    string8(out, super::palette::name(thread));
    string8(out, "Brother");
    string8(out, "Brother");
    u16le(out, 1); // one object
}

/// The PES file. `hoop_mm` picks the PES hoop code (100 × 100 or 130 × 180).
pub fn write(pattern: &Pattern, hoop_mm: [f64; 2], version: Version) -> Result<Vec<u8>, String> {
    let p = pattern.from_origin();
    check(&p)?;
    let (min_x, min_y, max_x, max_y) = p.extents();
    let (w, h) = (max_x - min_x, max_y - min_y);
    let thread = p.threads.first().copied().unwrap_or(20);
    let large = hoop_mm[0] > 100.0 || hoop_mm[1] > 100.0;
    let mut out = Vec::new();
    out.extend_from_slice(match version {
        Version::V1 => b"#PES0001",
        Version::V6 => b"#PES0060",
    });
    out.extend_from_slice(&[0; 4]); // PEC offset, patched below
    match version {
        Version::V1 => {
            u16le(&mut out, 1); // scale to fit
            u16le(&mut out, u16::from(large)); // 0: 100 × 100, 1: 130 × 180
            u16le(&mut out, 1); // one object
        }
        Version::V6 => header_v6(&mut out, large, &p.file_label(), thread),
    }
    out.extend_from_slice(&[0xFF, 0xFF, 0x00, 0x00]);
    string16(&mut out, "CEmbOne");
    for _ in 0..8 {
        i16le(&mut out, 0);
    }
    // The object's placement on PE-Design's page: centred in the hoop.
    let (hoop_w, hoop_h) = if large {
        (1300.0, 1800.0)
    } else {
        (1000.0, 1000.0)
    };
    for v in [1.0, 0.0, 0.0, 1.0] {
        f32le(&mut out, v);
    }
    f32le(&mut out, 350.0 + hoop_w / 2.0 - w as f32 / 2.0);
    f32le(&mut out, 100.0 + h as f32 + hoop_h / 2.0 - h as f32 / 2.0);
    for v in [1, 0, 0] {
        u16le(&mut out, v);
    }
    u16le(&mut out, w as u16);
    u16le(&mut out, h as u16);
    out.extend_from_slice(&[0; 8]);
    u16le(&mut out, 1); // one segment
    out.extend_from_slice(&[0xFF, 0xFF, 0x00, 0x00]);
    string16(&mut out, "CSewSeg");
    // The segment: stitches relative to the design's bottom-left (x right, y down to 0).
    let stitches: Vec<&Record> = p
        .records
        .iter()
        .filter(|r| r.command == Command::Stitch)
        .collect();
    u16le(&mut out, 0); // stitch segment
    u16le(&mut out, u16::from(thread));
    u16le(&mut out, stitches.len() as u16);
    for r in &stitches {
        i16le(&mut out, r.x - min_x);
        i16le(&mut out, r.y - max_y);
    }
    // Colour log: one block, its thread.
    u16le(&mut out, 1);
    u16le(&mut out, 0);
    u16le(&mut out, u16::from(thread));
    out.extend_from_slice(&[0; 4]); // no more objects
    if version == Version::V6 {
        // The object tree: none, then the order of the one colour block.
        out.extend_from_slice(&[0; 8]);
        out.extend_from_slice(&[0; 8]);
    }
    let pec_at = out.len() as u32;
    out[8..12].copy_from_slice(&pec_at.to_le_bytes());
    out.extend(pec(&p, thread));
    if version == Version::V6 {
        // Addendum: the palette index per colour, padding, a blank per colour, then its RGB.
        out.push(thread);
        out.resize(out.len() + 127, b' ');
        out.resize(out.len() + 0x90, 0);
        let [r, g, b] = super::palette::rgb(thread);
        out.extend_from_slice(&[b, g, r]);
        u16le(&mut out, 0);
    }
    Ok(out)
}

/// One coordinate delta: 7-bit short form, or 12-bit long form with its flags.
fn pec_value(out: &mut Vec<u8>, v: i32, flags: u16) {
    if flags == 0 && (-64..=63).contains(&v) {
        out.push((v & 0x7F) as u8);
    } else {
        let word = 0x8000 | flags | (v as u16 & 0x0FFF);
        out.extend_from_slice(&word.to_be_bytes());
    }
}

/// The PEC block: header, stitch block, icons.
fn pec(p: &Pattern, thread: u8) -> Vec<u8> {
    let (min_x, min_y, max_x, max_y) = p.extents();
    let mut out = Vec::with_capacity(PEC_HEADER + 2 * p.records.len() + 2 * ICON_BYTES);
    let label = p.file_label();
    out.extend_from_slice(format!("LA:{label:<16}\r").as_bytes());
    out.extend_from_slice(&[b' '; 12]);
    out.extend_from_slice(&[0xFF, 0x00]);
    out.push(ICON_ROW as u8);
    out.push(ICON_H as u8);
    out.extend_from_slice(&[b' '; 12]);
    out.push(0); // colours − 1
    out.push(thread);
    out.resize(PEC_HEADER, b' ');
    // Stitch block.
    let start = out.len();
    out.extend_from_slice(&[0x00, 0x00, 0, 0, 0]); // length patched below
    out.extend_from_slice(&[0x31, 0xFF, 0xF0]);
    u16le(&mut out, (max_x - min_x) as u16);
    u16le(&mut out, (max_y - min_y) as u16);
    out.extend_from_slice(&[0xE0, 0x01, 0xB0, 0x01]);
    // From the design's top-left to the start: two long jumps.
    pec_value(&mut out, -min_x, 0x1000);
    pec_value(&mut out, -min_y, 0x1000);
    let mut at = (0, 0);
    for r in &p.records {
        let flags = match r.command {
            Command::Stitch => 0,
            Command::Jump => 0x1000,
            Command::Trim => 0x2000,
            Command::ColorChange => 0, // single-colour designs only
        };
        pec_value(&mut out, r.x - at.0, flags);
        pec_value(&mut out, r.y - at.1, flags);
        at = (r.x, r.y);
    }
    out.push(0xFF);
    let length = (out.len() - start) as u32;
    out[start + 2..start + 5].copy_from_slice(&length.to_le_bytes()[..3]);
    // Icons: the whole design, then its one colour block.
    let icon = icon(p);
    out.extend_from_slice(&icon);
    out.extend_from_slice(&icon);
    out
}

/// A 48 × 38 one-bit picture of the design inside a frame (least significant bit first).
fn icon(p: &Pattern) -> Vec<u8> {
    let mut bits = vec![0u8; ICON_BYTES];
    let mut set = |x: usize, y: usize| {
        if x < ICON_W && y < ICON_H {
            bits[y * ICON_ROW + x / 8] |= 1 << (x % 8);
        }
    };
    // Frame (rows 1 and 36, columns 2 and 45), leaving the first row blank.
    for x in 4..ICON_W - 4 {
        set(x, 1);
        set(x, ICON_H - 2);
    }
    for y in 3..ICON_H - 3 {
        set(2, y);
        set(ICON_W - 3, y);
    }
    let (min_x, min_y, max_x, max_y) = p.extents();
    let (inner_w, inner_h) = (ICON_W - 10, ICON_H - 10);
    let scale = (inner_w as f64 / f64::from((max_x - min_x).max(1)))
        .min(inner_h as f64 / f64::from((max_y - min_y).max(1)));
    let to_icon = |r: &Record| {
        (
            5.0 + f64::from(r.x - min_x) * scale,
            5.0 + f64::from(r.y - min_y) * scale,
        )
    };
    for pair in p.records.windows(2) {
        let (a, b) = (to_icon(&pair[0]), to_icon(&pair[1]));
        let n = ((b.0 - a.0).abs().max((b.1 - a.1).abs()).ceil() as usize).max(1);
        for k in 0..=n {
            let t = k as f64 / n as f64;
            set(
                (a.0 + (b.0 - a.0) * t).round() as usize,
                (a.1 + (b.1 - a.1) * t).round() as usize,
            );
        }
    }
    bits
}

fn byte(bytes: &[u8], at: usize) -> Result<u8, String> {
    bytes
        .get(at)
        .copied()
        .ok_or_else(|| format!("truncated at byte {at}"))
}

fn signed(v: u16, bits: u32) -> i32 {
    let v = i32::from(v);
    if v >= 1 << (bits - 1) {
        v - (1 << bits)
    } else {
        v
    }
}

/// Reads a PES file's PEC block, as a Brother machine does: label, palette indices and
/// stitches (absolute, from the start, y down). Garbage and truncated files are errors.
pub fn read(bytes: &[u8]) -> Result<Pattern, String> {
    if bytes.len() < 12 || &bytes[..4] != b"#PES" {
        return Err("not a PES file (no #PES signature)".into());
    }
    let pec_at = u32::from_le_bytes(bytes[8..12].try_into().expect("4 bytes")) as usize;
    let pec = bytes
        .get(pec_at..)
        .filter(|p| p.len() >= PEC_HEADER + 20)
        .ok_or_else(|| format!("the PEC block at byte {pec_at} is missing or truncated"))?;
    if &pec[..3] != b"LA:" {
        return Err(format!("no PEC block at byte {pec_at} (no LA: label)"));
    }
    let label = String::from_utf8_lossy(&pec[3..19]).trim().to_string();
    let colours = usize::from(pec[48]) + 1;
    let threads = pec[49..49 + colours].to_vec();
    let block = &pec[PEC_HEADER..];
    let length = u32::from_le_bytes([block[2], block[3], block[4], 0]) as usize;
    if length > block.len() || length < 20 {
        return Err(format!(
            "the stitch block claims {length} bytes, {} are there",
            block.len()
        ));
    }
    // 00 00, u24, 31 FF F0, width, height, E0 01 B0 01: 16 bytes, then the offset jumps.
    let data = &block[..length];
    let mut i = 16;
    let value = |i: &mut usize| -> Result<(i32, u16), String> {
        let b = byte(data, *i)?;
        if b & 0x80 != 0 {
            let word = u16::from_be_bytes([b, byte(data, *i + 1)?]);
            *i += 2;
            Ok((signed(word & 0x0FFF, 12), word & 0x3000))
        } else {
            *i += 1;
            Ok((signed(u16::from(b), 7), 0))
        }
    };
    // The top-left offset (two long jumps).
    value(&mut i)?;
    value(&mut i)?;
    let mut records = Vec::new();
    let (mut x, mut y) = (0, 0);
    loop {
        let b = byte(data, i)?;
        if b == 0xFF {
            break;
        }
        if b == 0xFE && byte(data, i + 1)? == 0xB0 {
            records.push(Record {
                x,
                y,
                command: Command::ColorChange,
            });
            i += 3;
            continue;
        }
        let (dx, fx) = value(&mut i)?;
        let (dy, fy) = value(&mut i)?;
        x += dx;
        y += dy;
        let flags = fx | fy;
        let command = if flags & 0x2000 != 0 {
            Command::Trim
        } else if flags & 0x1000 != 0 {
            Command::Jump
        } else {
            Command::Stitch
        };
        records.push(Record { x, y, command });
    }
    if i + 1 != length {
        return Err(format!(
            "the stitch block ends at byte {} but claims {length}",
            i + 1
        ));
    }
    Ok(Pattern {
        records,
        threads,
        label,
    })
}
