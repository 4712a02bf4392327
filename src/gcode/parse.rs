//! A nom parser for the G-code dialect GRBL 1.1 accepts, line by line, with GRBL's own error
//! codes and the column of the fault.
//!
//! Spaces are ignored, letters are case-insensitive, `( … )` and `;` comments are dropped, a
//! leading `/` marks block delete, `$` lines are system commands passed through whole. Numbers
//! are `[+-]digits[.digits]` (no exponents, as GRBL reads them). One word per letter, except G
//! and M (one per modal group, checked by the interpreter). A letter GRBL does not know, or a
//! word given twice, is kept in the block's word order for the interpreter to refuse where the
//! firmware's word loop would (after the faults of the words before it).

use crate::machine::axes::AxisLetters;
use nom::IResult;
use nom::Parser;
use nom::bytes::complete::take_while;
use nom::character::complete::{char, one_of};
use nom::combinator::opt;

/// The longest line GRBL takes (after spaces and comments are stripped), `error:11` beyond.
pub const MAX_LINE: usize = 79;
/// Most G or M words one block may carry (one per modal group).
pub const MAX_CODES: usize = 6;
/// Most words a line of [`MAX_LINE`] characters can hold (two characters each).
const MAX_WORDS: usize = MAX_LINE / 2 + 1;

/// Why a line is rejected, with the GRBL error code it would get.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("column {column}: {message} (GRBL error:{code})")]
pub struct LineError {
    /// 1-based column of the offending character.
    pub column: usize,
    pub code: u8,
    pub message: String,
}

/// One parsed line. Lines are parsed one at a time and consumed at once, so the block stays
/// inline (no allocation per line in the estimator's hot loop).
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, PartialEq)]
pub enum Line {
    /// Nothing but spaces and comments.
    Empty,
    /// A `$` system command, without the `$`.
    System(String),
    Block(Block),
}

/// A block of words. G and M codes are kept as written, in tenths (G38.2 → 382).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Block {
    pub block_delete: bool,
    pub g: Codes,
    pub m: Codes,
    /// Values of the other words, indexed by [`word_slot`] (the first of a repeated word).
    pub values: [Option<f64>; SLOTS],
    /// Every word's letter, in the line's order.
    pub order: WordOrder,
}

/// A block's words in order: letter, column, and whether the letter came before.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WordOrder {
    len: u8,
    words: [(u8, u16); MAX_WORDS],
    repeated: u64,
}

impl Default for WordOrder {
    fn default() -> Self {
        WordOrder {
            len: 0,
            words: [(0, 0); MAX_WORDS],
            repeated: 0,
        }
    }
}

/// One word as written: its (uppercase) letter and column, and whether it repeats a letter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Word {
    pub letter: u8,
    pub column: usize,
    pub repeated: bool,
}

impl WordOrder {
    pub fn iter(&self) -> impl Iterator<Item = Word> + '_ {
        self.words[..self.len as usize]
            .iter()
            .enumerate()
            .map(|(i, &(letter, column))| Word {
                letter,
                column: usize::from(column),
                repeated: self.repeated & (1 << i) != 0,
            })
    }

    fn push(&mut self, letter: u8, column: usize, repeated: bool) -> bool {
        let i = self.len as usize;
        if i >= MAX_WORDS {
            return false;
        }
        self.words[i] = (letter, column.min(usize::from(u16::MAX)) as u16);
        if repeated {
            self.repeated |= 1 << i;
        }
        self.len += 1;
        true
    }
}

/// Up to [`MAX_CODES`] G or M codes, in tenths.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Codes {
    len: u8,
    codes: [u16; MAX_CODES],
}

impl Codes {
    pub fn iter(&self) -> impl Iterator<Item = u16> + '_ {
        self.codes[..self.len as usize].iter().copied()
    }

    pub fn contains(&self, code: u16) -> bool {
        self.iter().any(|c| c == code)
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    fn push(&mut self, code: u16) -> bool {
        if (self.len as usize) < MAX_CODES {
            self.codes[self.len as usize] = code;
            self.len += 1;
            true
        } else {
            false
        }
    }
}

/// The value words GRBL knows besides G and M (A, B and C only on a build with those axes).
pub const WORDS: &[u8; 16] = b"FSTNXYZIJKRPLABC";
const SLOTS: usize = 16;

/// Whether a build with `axes` reads `letter` as a value word: one GRBL knows ([`WORDS`]),
/// and for A, B and C only where the build has that axis.
pub fn reads_word(axes: AxisLetters, letter: u8) -> bool {
    match letter {
        b'A'..=b'C' => axes.has(letter),
        _ => word_slot(letter).is_some(),
    }
}

/// Index of a value word's letter in [`Block::values`] (uppercase letters only).
pub const fn word_slot(letter: u8) -> Option<usize> {
    let mut i = 0;
    while i < WORDS.len() {
        if WORDS[i] == letter {
            return Some(i);
        }
        i += 1;
    }
    None
}

impl Block {
    pub fn get(&self, letter: u8) -> Option<f64> {
        word_slot(letter).and_then(|i| self.values[i])
    }

    /// Whether any of X, Y, Z is present.
    pub fn has_axis(&self) -> bool {
        self.get(b'X').is_some() || self.get(b'Y').is_some() || self.get(b'Z').is_some()
    }
}

fn err(column: usize, code: u8, message: impl Into<String>) -> LineError {
    LineError {
        column,
        code,
        message: message.into(),
    }
}

/// A GRBL number: `[+-]digits[.digits]`, at least one digit.
fn number(input: &str) -> IResult<&str, f64> {
    let (rest, (sign, int, frac)) = (
        opt(one_of("+-")),
        take_while(|c: char| c.is_ascii_digit()),
        opt((char('.'), take_while(|c: char| c.is_ascii_digit()))),
    )
        .parse(input)?;
    let frac = frac.map_or("", |(_, f)| f);
    if int.is_empty() && frac.is_empty() {
        return Err(nom::Err::Error(nom::error::Error::new(
            input,
            nom::error::ErrorKind::Digit,
        )));
    }
    let mut v = 0.0f64;
    for b in int.bytes() {
        v = v * 10.0 + f64::from(b - b'0');
    }
    let mut scale = 0.1;
    for b in frac.bytes() {
        v += f64::from(b - b'0') * scale;
        scale *= 0.1;
    }
    Ok((rest, if sign == Some('-') { -v } else { v }))
}

/// The line as a sender transmits it: spaces and comments stripped (GRBL ignores them, and
/// every byte saved is serial bandwidth).
pub fn compact(text: &str) -> Result<String, LineError> {
    strip(text).map(|(s, _)| s)
}

/// Strips spaces and comments, keeping the column of each kept character.
fn strip(text: &str) -> Result<(String, Vec<usize>), LineError> {
    let mut out = String::with_capacity(text.len());
    let mut cols = Vec::with_capacity(text.len());
    let mut in_paren = None;
    for (i, c) in text.chars().enumerate() {
        let col = i + 1;
        if let Some(open) = in_paren {
            if c == ')' {
                in_paren = None;
            } else if c == '(' {
                return Err(err(
                    col,
                    1,
                    format!("comment opened at column {open} is not closed"),
                ));
            }
            continue;
        }
        match c {
            '(' => in_paren = Some(col),
            ';' => break,
            ' ' | '\t' | '\r' | '\n' => {}
            _ => {
                out.push(c);
                cols.push(col);
            }
        }
    }
    if let Some(open) = in_paren {
        return Err(err(open, 1, "comment is not closed"));
    }
    Ok((out, cols))
}

/// Parses one line of G-code (without its newline).
pub fn parse_line(text: &str) -> Result<Line, LineError> {
    let trimmed = text.trim_start();
    if let Some(sys) = trimmed.strip_prefix('$') {
        return Ok(Line::System(sys.trim_end().to_string()));
    }
    let (clean, cols) = strip(text)?;
    if clean.len() > MAX_LINE {
        return Err(err(
            cols.get(MAX_LINE).copied().unwrap_or(1),
            11,
            format!("line has {} characters, GRBL takes {MAX_LINE}", clean.len()),
        ));
    }
    if clean.is_empty() {
        return Ok(Line::Empty);
    }
    let mut block = Block::default();
    let mut rest = clean.as_str();
    if let Some(r) = rest.strip_prefix('/') {
        block.block_delete = true;
        rest = r;
    }
    while !rest.is_empty() {
        let at = clean.len() - rest.len();
        let col = cols.get(at).copied().unwrap_or(1);
        let c = rest.as_bytes()[0];
        if !c.is_ascii_alphabetic() {
            return Err(err(
                col,
                1,
                format!(
                    "expected a letter, found {:?}",
                    rest.chars().next().unwrap_or(' ')
                ),
            ));
        }
        let letter = c.to_ascii_uppercase();
        let (after, value) = number(&rest[1..])
            .map_err(|_| err(col + 1, 2, format!("{} needs a number", letter as char)))?;
        match letter {
            b'G' | b'M' => {
                let tenths = value * 10.0;
                if value < 0.0 || (tenths - tenths.round()).abs() > 1e-6 {
                    return Err(err(
                        col,
                        20,
                        format!("{}{value} is not a command", letter as char),
                    ));
                }
                let codes = if letter == b'G' {
                    &mut block.g
                } else {
                    &mut block.m
                };
                if !codes.push(tenths.round() as u16) {
                    return Err(err(col, 21, "too many commands in one block"));
                }
            }
            _ => {}
        }
        let slot = word_slot(letter);
        let repeated = slot.is_some_and(|i| block.values[i].is_some());
        if let Some(i) = slot.filter(|_| !repeated) {
            block.values[i] = Some(value);
        }
        if !block.order.push(letter, col, repeated) {
            return Err(err(col, 11, "too many words in one line"));
        }
        rest = after;
    }
    Ok(Line::Block(block))
}

/// A line that failed, with its 1-based line number.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("line {line}, {error}")]
pub struct ProgramError {
    pub line: usize,
    pub error: LineError,
}

/// Parses a whole program; the first bad line is an error naming its line and column.
pub fn parse_program(text: &str) -> Result<Vec<Line>, ProgramError> {
    text.lines()
        .enumerate()
        .map(|(i, l)| parse_line(l).map_err(|error| ProgramError { line: i + 1, error }))
        .collect()
}
