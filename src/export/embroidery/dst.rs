//! Tajima DST: a 512-byte header of `\r`-terminated fields, then 3-byte records of balanced
//! ternary moves (y up), ending `00 00 F3`.
//!
//! The header's extents are written in Tajima's meaning, about the start point with y up:
//! `+X` the farthest right, `-X` the farthest left, `+Y` the farthest up, `-Y` the farthest
//! down. (pyembroidery swaps `+Y` and `-Y`; readers use the values only for framing.)

use super::{Command, Pattern, Record};

/// Longest move of one record per axis, in 0.1 mm.
pub const MAX_MOVE: i32 = 121;
const HEADER: usize = 512;

/// Balanced-ternary digit weights and their bits: (weight, byte, +bit, −bit) for x, then y.
const X_BITS: [(i32, usize, u8, u8); 5] = [
    (81, 2, 0x04, 0x08),
    (27, 1, 0x04, 0x08),
    (9, 0, 0x04, 0x08),
    (3, 1, 0x01, 0x02),
    (1, 0, 0x01, 0x02),
];
const Y_BITS: [(i32, usize, u8, u8); 5] = [
    (81, 2, 0x20, 0x10),
    (27, 1, 0x20, 0x10),
    (9, 0, 0x20, 0x10),
    (3, 1, 0x80, 0x40),
    (1, 0, 0x80, 0x40),
];

fn encode_axis(mut v: i32, bits: &[(i32, usize, u8, u8); 5], out: &mut [u8; 3]) {
    for &(weight, byte, plus, minus) in bits {
        // Balanced ternary: the digit that leaves the remainder within ±weight/2.
        if v > weight / 2 {
            out[byte] |= plus;
            v -= weight;
        } else if v < -(weight / 2) {
            out[byte] |= minus;
            v += weight;
        }
    }
    debug_assert_eq!(v, 0, "move beyond ±121");
}

fn decode_axis(r: &[u8; 3], bits: &[(i32, usize, u8, u8); 5]) -> i32 {
    bits.iter().fold(0, |acc, &(weight, byte, plus, minus)| {
        acc + if r[byte] & plus != 0 { weight } else { 0 }
            - if r[byte] & minus != 0 { weight } else { 0 }
    })
}

/// One record: a move of `(dx, dy)` (y down, as sld keeps it) with its command.
fn record(dx: i32, dy: i32, command: Command) -> [u8; 3] {
    let mut r = [0u8, 0, 0x03];
    encode_axis(dx, &X_BITS, &mut r);
    encode_axis(-dy, &Y_BITS, &mut r);
    match command {
        Command::Stitch => {}
        Command::Jump | Command::Trim => r[2] |= 0x80,
        Command::ColorChange => r[2] |= 0xC0,
    }
    r
}

fn field(out: &mut Vec<u8>, text: &str) {
    out.extend_from_slice(text.as_bytes());
    out.push(b'\r');
}

/// The file. The pattern's records must move at most [`MAX_MOVE`] per axis between records
/// (sld's plans split longer stitches); the first record is the start, written as a stitch in
/// place.
pub fn write(pattern: &Pattern) -> Vec<u8> {
    let p = pattern.from_origin();
    let (min_x, min_y, max_x, max_y) = p.extents();
    let end = p.records.last().map_or((0, 0), |r| (r.x, r.y));
    let colour_changes = p
        .records
        .iter()
        .filter(|r| r.command == Command::ColorChange)
        .count();
    let mut out = Vec::with_capacity(HEADER + 3 * (p.records.len() + 1));
    let label = p.file_label();
    field(&mut out, &format!("LA:{label:<16}"));
    field(&mut out, &format!("ST:{:>7}", p.records.len() + 1));
    field(&mut out, &format!("CO:{colour_changes:>3}"));
    // Tajima's y is up: the farthest up is the most negative y here.
    field(&mut out, &format!("+X:{:>5}", max_x.max(0)));
    field(&mut out, &format!("-X:{:>5}", (-min_x).max(0)));
    field(&mut out, &format!("+Y:{:>5}", (-min_y).max(0)));
    field(&mut out, &format!("-Y:{:>5}", max_y.max(0)));
    let signed = |v: i32| format!("{}{:>5}", if v < 0 { '-' } else { '+' }, v.abs());
    field(&mut out, &format!("AX:{}", signed(end.0)));
    field(&mut out, &format!("AY:{}", signed(-end.1)));
    field(&mut out, "MX:+    0");
    field(&mut out, "MY:+    0");
    field(&mut out, "PD:******");
    out.push(0x1A);
    out.resize(HEADER, b' ');
    let mut at = (0, 0);
    for r in &p.records {
        out.extend_from_slice(&record(r.x - at.0, r.y - at.1, r.command));
        at = (r.x, r.y);
    }
    out.extend_from_slice(&[0x00, 0x00, 0xF3]);
    out
}

/// Reads a DST file: records as absolute positions (y down) from the start. A file without its
/// header, with a record that is not a DST record, or without the end record is an error.
pub fn read(bytes: &[u8]) -> Result<Pattern, String> {
    if bytes.len() < HEADER {
        return Err(format!(
            "truncated: {} bytes, a DST header alone is {HEADER}",
            bytes.len()
        ));
    }
    if &bytes[..3] != b"LA:" {
        return Err("not a DST file (no LA: field at the start)".into());
    }
    let label = String::from_utf8_lossy(&bytes[3..19.min(bytes.len())])
        .split('\r')
        .next()
        .unwrap_or("")
        .trim()
        .to_string();
    let mut records = Vec::new();
    let (mut x, mut y) = (0i32, 0i32);
    let body = &bytes[HEADER..];
    for (i, chunk) in body.chunks(3).enumerate() {
        let r: [u8; 3] = chunk
            .try_into()
            .map_err(|_| format!("truncated: record {} is cut short", i + 1))?;
        if r[2] & 0xF3 == 0xF3 && r[0] == 0 && r[1] == 0 {
            return Ok(Pattern {
                records,
                threads: vec![20],
                label,
            });
        }
        if r[2] & 0x03 != 0x03 {
            return Err(format!(
                "record {} at byte {} is not a DST record ({:02X} {:02X} {:02X})",
                i + 1,
                HEADER + 3 * i,
                r[0],
                r[1],
                r[2]
            ));
        }
        x += decode_axis(&r, &X_BITS);
        y -= decode_axis(&r, &Y_BITS);
        let command = match r[2] & 0xC0 {
            0xC0 => Command::ColorChange,
            0x80 => Command::Jump,
            _ => Command::Stitch,
        };
        records.push(Record { x, y, command });
    }
    Err("truncated: no end-of-file record (00 00 F3)".into())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_move_within_the_range_round_trips() {
        for dx in -MAX_MOVE..=MAX_MOVE {
            for dy in [-MAX_MOVE, -40, -1, 0, 1, 13, MAX_MOVE] {
                let r = record(dx, dy, Command::Stitch);
                assert_eq!(decode_axis(&r, &X_BITS), dx);
                assert_eq!(-decode_axis(&r, &Y_BITS), dy);
            }
        }
    }

    #[test]
    fn the_fact_sheets_records() {
        // A stitch in place, a jump, a colour change.
        assert_eq!(record(0, 0, Command::Stitch), [0, 0, 0x03]);
        assert_eq!(record(0, 0, Command::Jump), [0, 0, 0x83]);
        assert_eq!(record(0, 0, Command::ColorChange), [0, 0, 0xC3]);
        // +1 x is bit 0 of byte 0; +1 y (up, so −1 here) is bit 7.
        assert_eq!(record(1, 0, Command::Stitch), [0x01, 0, 0x03]);
        assert_eq!(record(0, -1, Command::Stitch), [0x80, 0, 0x03]);
        assert_eq!(record(81, 0, Command::Stitch), [0, 0, 0x07]);
    }
}
