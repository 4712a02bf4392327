//! GRBL's responses: every kind of line, exact `ok`, unknown status fields tolerated.

use sld::grbl::protocol::{Response, State, alarm_meaning, error_meaning, parse_response};

#[test]
fn acknowledgements_match_exactly() {
    assert_eq!(parse_response("ok"), Response::Ok);
    assert_eq!(parse_response("ok\r\n"), Response::Ok);
    assert_eq!(parse_response("error:25"), Response::Error(25));
    assert_eq!(parse_response("ALARM:3"), Response::Alarm(3));
    // Never a substring match.
    for line in [
        "[MSG:ok]",
        "looking ok",
        "okay",
        "ok ",
        "error:",
        "error:x",
        "error:999",
    ] {
        assert!(
            !matches!(parse_response(line), Response::Ok | Response::Error(_)),
            "{line:?}"
        );
    }
    assert_eq!(error_meaning(25), "repeated word in block");
    assert!(alarm_meaning(2).contains("soft limit"));
    assert_eq!(error_meaning(200), "unknown error");
}

#[test]
fn banner_messages_and_settings() {
    assert_eq!(
        parse_response("Grbl 1.1h ['$' for help]"),
        Response::Banner {
            version: "1.1h".into()
        }
    );
    assert_eq!(
        parse_response("[MSG:'$H'|'$X' to unlock]"),
        Response::Message {
            kind: "MSG".into(),
            text: "'$H'|'$X' to unlock".into()
        }
    );
    assert_eq!(
        parse_response("[GC:G0 G54 G17 G21 G90 G94 M5 M9 T0 F0 S0]"),
        Response::Message {
            kind: "GC".into(),
            text: "G0 G54 G17 G21 G90 G94 M5 M9 T0 F0 S0".into()
        }
    );
    assert!(
        matches!(parse_response("[VER:1.1h.20190825:]"), Response::Message { kind, .. } if kind == "VER")
    );
    assert!(
        matches!(parse_response("[OPT:V,15,128]"), Response::Message { kind, text } if kind == "OPT" && text == "V,15,128")
    );
    assert_eq!(
        parse_response("$110=500.000"),
        Response::Setting {
            number: 110,
            value: 500.0
        }
    );
    assert_eq!(
        parse_response("$32=1"),
        Response::Setting {
            number: 32,
            value: 1.0
        }
    );
    assert_eq!(parse_response(">G54:ok"), Response::Other(">G54:ok".into()));
}

#[test]
fn status_reports_with_all_fields() {
    let r = parse_response(
        "<Hold:1|MPos:10.000,-2.500,0.000|Bf:12,96|Ln:42|FS:1500,800|Pn:XZ|WCO:1.000,2.000,0.000|Ov:100,50,120|A:SF>",
    );
    let Response::Status(s) = r else {
        panic!("{r:?}")
    };
    assert_eq!(s.state, Some(State::Hold(1)));
    assert_eq!(s.machine_position, Some([10.0, -2.5, 0.0]));
    assert_eq!(s.buffer, Some((12, 96)));
    assert_eq!(s.line, Some(42));
    assert_eq!((s.feed, s.spindle), (Some(1500.0), Some(800.0)));
    assert_eq!(s.pins.as_deref(), Some("XZ"));
    assert_eq!(s.work_offset, Some([1.0, 2.0, 0.0]));
    assert_eq!(s.overrides, Some([100, 50, 120]));
    assert_eq!(s.accessories.as_deref(), Some("SF"));
    assert!(s.unknown.is_empty());
    // WPos instead of MPos, F alone, and a field this parser does not know.
    let Response::Status(s) = parse_response("<Idle|WPos:0.000,0.000,0.000|F:0|Zz:7>") else {
        panic!()
    };
    assert_eq!(s.state, Some(State::Idle));
    assert_eq!(s.work_position, Some([0.0; 3]));
    assert_eq!(s.feed, Some(0.0));
    assert_eq!(s.unknown, vec![("Zz".to_string(), "7".to_string())]);
    for (text, state) in [
        ("Door:2", State::Door(2)),
        ("Alarm", State::Alarm),
        ("Run", State::Run),
        ("Check", State::Check),
    ] {
        let Response::Status(s) = parse_response(&format!("<{text}|MPos:0,0,0>")) else {
            panic!()
        };
        assert_eq!(s.state, Some(state));
    }
    // A truncated report is not a status.
    assert!(matches!(
        parse_response("<Idle|MPos:0.000,0"),
        Response::Other(_)
    ));
}

proptest::proptest! {
    #[test]
    fn never_panics(bytes in proptest::collection::vec(proptest::prelude::any::<u8>(), 0..100)) {
        let _ = parse_response(&String::from_utf8_lossy(&bytes));
    }
}
