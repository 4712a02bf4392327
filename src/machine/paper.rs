//! Paper sizes for plotters: ISO A4 and A3 and US letter, landscape unless `-portrait`.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

/// A sheet of paper.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Paper {
    pub size: Sheet,
    /// Taller than wide.
    pub portrait: bool,
}

/// The sheets sld knows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Sheet {
    A4,
    A3,
    Letter,
}

impl Paper {
    /// Width and height in mm, as the sheet lies on the bed.
    pub fn size_mm(self) -> [f64; 2] {
        let [long, short] = match self.size {
            Sheet::A4 => [297.0, 210.0],
            Sheet::A3 => [420.0, 297.0],
            Sheet::Letter => [279.4, 215.9],
        };
        if self.portrait {
            [short, long]
        } else {
            [long, short]
        }
    }
}

impl fmt::Display for Paper {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let name = match self.size {
            Sheet::A4 => "A4",
            Sheet::A3 => "A3",
            Sheet::Letter => "letter",
        };
        f.write_str(name)?;
        if self.portrait {
            f.write_str("-portrait")?;
        }
        Ok(())
    }
}

impl FromStr for Paper {
    type Err = String;

    fn from_str(text: &str) -> Result<Self, String> {
        let lower = text.trim().to_ascii_lowercase();
        let (name, portrait) = match lower.strip_suffix("-portrait") {
            Some(name) => (name, true),
            None => (lower.strip_suffix("-landscape").unwrap_or(&lower), false),
        };
        let size = match name {
            "a4" => Sheet::A4,
            "a3" => Sheet::A3,
            "letter" => Sheet::Letter,
            _ => {
                return Err(format!(
                    "unknown paper {text:?}: expected A4, A3 or letter (landscape), or with \
                     -portrait"
                ));
            }
        };
        Ok(Paper { size, portrait })
    }
}

impl Serialize for Paper {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&self.to_string())
    }
}

impl<'de> Deserialize<'de> for Paper {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let text = String::deserialize(d)?;
        text.parse().map_err(serde::de::Error::custom)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_read_back_and_portrait_turns_the_sheet() {
        let a4: Paper = "A4".parse().unwrap();
        assert_eq!(a4.size_mm(), [297.0, 210.0]);
        let tall: Paper = "a3-portrait".parse().unwrap();
        assert_eq!(tall.size_mm(), [297.0, 420.0]);
        assert_eq!(tall.to_string().parse::<Paper>().unwrap(), tall);
        assert_eq!("Letter".parse::<Paper>().unwrap().size_mm(), [279.4, 215.9]);
        assert!("B5".parse::<Paper>().unwrap_err().contains("B5"));
    }
}
