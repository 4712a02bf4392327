//! Every line of `fixtures/grbl-verdicts/verdicts.tsv` gets the verdict the real GRBL 1.1h
//! firmware gave it (sent alone to a freshly booted, idle machine of the default build):
//! `ok`, or the same `error:N`. Lines the firmware accepts and then alarms on (a probe that
//! finds nothing, `ALARM:5`) or pauses at (`M0`) pass the check: their verdict depends on the
//! machine, not on the line.

use sld::gcode::interpret::MachineState;
use sld::gcode::parse::{Line, parse_line};

/// The checker's verdict on one line, as GRBL would print it.
fn verdict(text: &str) -> String {
    let mut state = MachineState::new(0.002);
    let mut actions = Vec::new();
    match parse_line(text) {
        Err(e) => format!("error:{}", e.code),
        Ok(Line::Block(b)) => match state.apply(&b, &mut actions) {
            Ok(()) => "ok".into(),
            Err(e) => format!("error:{}", e.code),
        },
        Ok(_) => "ok".into(),
    }
}

#[test]
fn every_line_gets_the_firmwares_verdict() {
    let table = std::fs::read_to_string("fixtures/grbl-verdicts/verdicts.tsv").unwrap();
    let mut wrong = Vec::new();
    let mut rows = 0;
    for row in table.lines().skip(1) {
        let cols: Vec<&str> = row.split('\t').collect();
        let (line, firmware) = (cols[0], cols[1]);
        rows += 1;
        let want = if firmware.starts_with("ALARM") || firmware == "none" {
            "ok"
        } else {
            firmware
        };
        let got = verdict(line);
        if got != want {
            wrong.push(format!("{line:?}: firmware {firmware}, sld {got}"));
        }
    }
    assert!(rows >= 72, "{rows} rows");
    assert!(
        wrong.is_empty(),
        "{} of {rows} differ:\n{}",
        wrong.len(),
        wrong.join("\n")
    );
}
