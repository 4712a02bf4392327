//! The axes a machine's GRBL build has, `[grbl] axes` in a profile: X, Y and Z always, and A,
//! B or C where the build was compiled with them (a 3-D wire bender's). The G-code pre-check
//! refuses a word for an axis the build lacks, as the firmware does (error:20).

/// The axes a GRBL build has beyond X, Y and Z (A, B, C: a 4- or 5-axis build such as a
/// 3-D wire bender's): its parser refuses a word for an axis it lacks (error:20), as it
/// refuses any letter it does not know.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct AxisLetters {
    /// Bit 0: A, 1: B, 2: C.
    extra: u8,
}

impl AxisLetters {
    /// Whether the build has the axis `letter` (X, Y, Z always; A, B, C when built with them).
    pub fn has(self, letter: u8) -> bool {
        match letter {
            b'X' | b'Y' | b'Z' => true,
            b'A'..=b'C' => self.extra & (1 << (letter - b'A')) != 0,
            _ => false,
        }
    }
}

impl std::fmt::Display for AxisLetters {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("XYZ")?;
        for letter in [b'A', b'B', b'C'] {
            if self.has(letter) {
                write!(f, "{}", letter as char)?;
            }
        }
        Ok(())
    }
}

impl std::str::FromStr for AxisLetters {
    type Err = String;

    fn from_str(text: &str) -> Result<Self, String> {
        let rest = text.strip_prefix("XYZ").ok_or_else(|| {
            format!("{text:?}: the axes are \"XYZ\" and then any of A, B, C (\"XYZA\")")
        })?;
        let mut axes = AxisLetters::default();
        for c in rest.bytes() {
            if !(b'A'..=b'C').contains(&c) || axes.has(c) {
                return Err(format!(
                    "{text:?}: after XYZ only A, B and C, each once (\"XYZA\")"
                ));
            }
            axes.extra |= 1 << (c - b'A');
        }
        Ok(axes)
    }
}

impl serde::Serialize for AxisLetters {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&self.to_string())
    }
}

impl<'de> serde::Deserialize<'de> for AxisLetters {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let text = String::deserialize(d)?;
        text.parse().map_err(serde::de::Error::custom)
    }
}
