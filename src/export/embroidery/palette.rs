//! Brother's 64-thread chart, the palette PEC files index (1–64), and thread choice by name,
//! number or colour (nearest by RGB distance). Where the chart repeats a name (Flesh Pink,
//! Orange, Cream Yellow) the later entry is prefixed "Light" here so names stay unique.

/// Name and sRGB colour of Brother threads 1–64.
pub const BROTHER: [(&str, [u8; 3]); 64] = [
    ("Prussian Blue", [14, 31, 124]),
    ("Blue", [10, 85, 163]),
    ("Teal Green", [0, 135, 119]),
    ("Cornflower Blue", [75, 107, 175]),
    ("Red", [237, 23, 31]),
    ("Reddish Brown", [209, 92, 0]),
    ("Magenta", [145, 54, 151]),
    ("Light Lilac", [228, 154, 203]),
    ("Lilac", [145, 95, 172]),
    ("Mint Green", [158, 214, 125]),
    ("Deep Gold", [232, 169, 0]),
    ("Orange", [254, 186, 53]),
    ("Yellow", [255, 255, 0]),
    ("Lime Green", [112, 188, 31]),
    ("Brass", [186, 152, 0]),
    ("Silver", [168, 168, 168]),
    ("Russet Brown", [125, 111, 0]),
    ("Cream Brown", [255, 255, 179]),
    ("Pewter", [79, 85, 86]),
    ("Black", [0, 0, 0]),
    ("Ultramarine", [11, 61, 145]),
    ("Royal Purple", [119, 1, 118]),
    ("Dark Gray", [41, 49, 51]),
    ("Dark Brown", [42, 19, 1]),
    ("Deep Rose", [246, 74, 138]),
    ("Light Brown", [178, 118, 36]),
    ("Salmon Pink", [252, 187, 197]),
    ("Vermillion", [254, 55, 15]),
    ("White", [240, 240, 240]),
    ("Violet", [106, 28, 138]),
    ("Seacrest", [168, 221, 196]),
    ("Sky Blue", [37, 132, 187]),
    ("Pumpkin", [254, 179, 67]),
    ("Cream Yellow", [255, 243, 107]),
    ("Khaki", [208, 166, 96]),
    ("Clay Brown", [209, 84, 0]),
    ("Leaf Green", [102, 186, 73]),
    ("Peacock Blue", [19, 74, 70]),
    ("Gray", [135, 135, 135]),
    ("Warm Gray", [216, 204, 198]),
    ("Dark Olive", [67, 86, 7]),
    ("Flesh Pink", [253, 217, 222]),
    ("Pink", [249, 147, 188]),
    ("Deep Green", [0, 56, 34]),
    ("Lavender", [178, 175, 212]),
    ("Wisteria Violet", [104, 106, 176]),
    ("Beige", [239, 227, 185]),
    ("Carmine", [247, 56, 102]),
    ("Amber Red", [181, 75, 100]),
    ("Olive Green", [19, 43, 26]),
    ("Dark Fuchsia", [199, 1, 86]),
    ("Tangerine", [254, 158, 50]),
    ("Light Blue", [168, 222, 235]),
    ("Emerald Green", [0, 103, 62]),
    ("Purple", [78, 41, 144]),
    ("Moss Green", [47, 126, 32]),
    ("Light Flesh Pink", [255, 204, 204]),
    ("Harvest Gold", [255, 217, 17]),
    ("Electric Blue", [9, 91, 166]),
    ("Lemon Yellow", [240, 249, 112]),
    ("Fresh Green", [227, 243, 91]),
    ("Light Orange", [255, 153, 0]),
    ("Light Cream Yellow", [255, 240, 141]),
    ("Applique", [255, 200, 200]),
];

/// The palette index (1–64) of `spec`: a thread name (any case), its number, or `#rrggbb`
/// matched to the nearest thread.
pub fn thread(spec: &str) -> Result<u8, String> {
    let s = spec.trim();
    if let Some(hex) = s.strip_prefix('#') {
        let v = u32::from_str_radix(hex, 16)
            .ok()
            .filter(|_| hex.len() == 6)
            .ok_or_else(|| format!("--thread {spec:?}: expected #rrggbb"))?;
        return Ok(nearest([(v >> 16) as u8, (v >> 8) as u8, v as u8]));
    }
    if let Ok(n) = s.parse::<u8>() {
        return if (1..=64).contains(&n) {
            Ok(n)
        } else {
            Err(format!("--thread {n}: Brother threads are numbered 1–64"))
        };
    }
    BROTHER
        .iter()
        .position(|(name, _)| name.eq_ignore_ascii_case(s))
        .map(|i| i as u8 + 1)
        .ok_or_else(|| {
            format!("--thread {spec:?}: not a Brother thread name (e.g. Black, Red, Sky Blue), number or #rrggbb")
        })
}

/// The thread nearest to `rgb`.
pub fn nearest(rgb: [u8; 3]) -> u8 {
    let d = |c: [u8; 3]| {
        (0..3)
            .map(|i| (i32::from(c[i]) - i32::from(rgb[i])).pow(2))
            .sum::<i32>()
    };
    (0..64)
        .min_by_key(|&i| d(BROTHER[i].1))
        .map_or(20, |i| i as u8 + 1)
}

/// Colour of thread `index` (1–64); black for anything else.
pub fn rgb(index: u8) -> [u8; 3] {
    BROTHER
        .get(usize::from(index).wrapping_sub(1))
        .map_or([0, 0, 0], |t| t.1)
}

/// Name of thread `index`.
pub fn name(index: u8) -> &'static str {
    BROTHER
        .get(usize::from(index).wrapping_sub(1))
        .map_or("unknown", |t| t.0)
}
