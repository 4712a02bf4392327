//! The G-code parser and GRBL's motion model against closed-form timings: the ideal trapezoids
//! of the planner, which the firmware's step timing (whole steps, whole timer cycles) stretches
//! by at most [`STEP_TIMING`], plus its `$1` hold before each sync; and a parser that never
//! panics.

use std::path::Path;

use proptest::prelude::*;
use sld::estimate::estimate;
use sld::gcode::parse::{Line, parse_line, parse_program};
use sld::machine::{Axes, GrblSettings};

/// How much longer than the ideal trapezoid the firmware's steps take: each step lasts a whole
/// number of timer cycles, rounded up, plus the one cycle of the timer's reload.
const STEP_TIMING: f64 = 0.002;

/// GRBL's `$1` default: the steppers are held 25 ms each time motion runs dry before a sync.
const IDLE_LOCK: f64 = 0.025;

/// Time of a block from entry to exit speed (squared) under acceleration `a`: the ideal
/// trapezoid (or triangle).
fn block_time(length: f64, entry_sqr: f64, exit_sqr: f64, nominal: f64, a: f64) -> f64 {
    let (v0, v1) = (entry_sqr.sqrt(), exit_sqr.sqrt());
    let accel_d = (nominal * nominal - entry_sqr) / (2.0 * a);
    let decel_d = (nominal * nominal - exit_sqr) / (2.0 * a);
    if accel_d + decel_d <= length {
        (nominal - v0) / a + (nominal - v1) / a + (length - accel_d - decel_d) / nominal
    } else {
        let peak = ((2.0 * a * length + entry_sqr + exit_sqr) / 2.0).sqrt();
        (2.0 * peak - v0 - v1) / a
    }
}

/// 600 mm/min feeds are allowed, 10 mm/s² on every axis, GRBL's $11 and $12 defaults.
fn settings() -> GrblSettings {
    GrblSettings {
        baud: 115200,
        max_rate_mm_min: Axes {
            x: 6000.0,
            y: 6000.0,
            z: 6000.0,
        },
        acceleration_mm_s2: Axes {
            x: 10.0,
            y: 10.0,
            z: 10.0,
        },
        junction_deviation_mm: 0.01,
        arc_tolerance_mm: 0.002,
        spindle_max: 1000.0,
        spindle_min: 0.0,
        laser_mode: true,
        rx_buffer_bytes: 128,
        steps_per_mm: Axes {
            x: 250.0,
            y: 250.0,
            z: 250.0,
        },
        stepper_idle_lock_ms: 25,
        homing: false,
        axes: Default::default(),
    }
}

fn close(a: f64, b: f64, rel: f64) -> bool {
    (a - b).abs() <= rel * b.abs().max(1e-9)
}

/// The firmware's time for an ideal `t`: never shorter, at most [`STEP_TIMING`] longer.
fn stepped(actual: f64, ideal: f64) -> bool {
    actual >= ideal - 1e-9 && actual <= ideal * (1.0 + STEP_TIMING)
}

#[test]
fn single_move_with_and_without_cruise() {
    // 100 mm at 10 mm/s, 10 mm/s²: 1 s up (5 mm), 9 s cruise (90 mm), 1 s down.
    let e = estimate("M4 S1000\nG1 X100 F600\n", &settings(), None).unwrap();
    assert!(stepped(e.total_seconds, 11.0), "{}", e.total_seconds);
    assert!(close(e.cut_length_mm, 100.0, 1e-12));
    assert!(close(e.laser_on_seconds, e.total_seconds, 1e-9));
    // 2 mm: a triangle peaking at √(a·L) = √20 mm/s.
    let e = estimate("G1 X2 F600\n", &settings(), None).unwrap();
    assert!(stepped(e.total_seconds, 2.0 * 20f64.sqrt() / 10.0));
    // G0 runs at the axes' maximum rate: 100 mm/s would need 1,000 mm to reach, so a triangle.
    let e = estimate("G0 X100\n", &settings(), None).unwrap();
    assert!(stepped(
        e.total_seconds,
        2.0 * (10.0f64 * 100.0).sqrt() / 10.0
    ));
    assert!(close(e.travel_seconds, e.total_seconds, 1e-12));
    // A diagonal is limited by each axis: at 45° each axis carries 1/√2 of the acceleration.
    let mut s = settings();
    s.acceleration_mm_s2.y = 5.0;
    let e = estimate("G1 X30 Y40 F600\n", &s, None).unwrap();
    let a = (10.0f64 / 0.6).min(5.0 / 0.8);
    assert!(stepped(
        e.total_seconds,
        block_time(50.0, 0.0, 0.0, 10.0, a)
    ));
}

#[test]
fn square_corners_take_the_junction_deviation_speed() {
    let g = "G1 X10 F600\nY10\nX0\nY0\n";
    let e = estimate(g, &settings(), None).unwrap();
    // 90° corners: sin(θ/2) = √½, junction acceleration along (u₂ − u₁) is 10·√2.
    let s = 0.5f64.sqrt();
    let vj2 = 10.0 * 2f64.sqrt() * 0.01 * s / (1.0 - s);
    let side = |v0: f64, v1: f64| block_time(10.0, v0, v1, 10.0, 10.0);
    let expected = side(0.0, vj2) + 2.0 * side(vj2, vj2) + side(vj2, 0.0);
    assert!(
        stepped(e.total_seconds, expected),
        "{} vs {expected}",
        e.total_seconds
    );
    assert_eq!(e.moves, 4);
    // A reversal stops; a straight continuation does not slow down.
    let back = estimate("G1 X10 F600\nX0\n", &settings(), None).unwrap();
    assert!(stepped(
        back.total_seconds,
        2.0 * block_time(10.0, 0.0, 0.0, 10.0, 10.0)
    ));
    let on = estimate("G1 X50 F600\nX100\n", &settings(), None).unwrap();
    assert!(stepped(on.total_seconds, 11.0));
}

#[test]
fn tiny_segments_are_capped_by_the_fifteen_block_lookahead() {
    // 2,000 collinear 0.1 mm moves: the planner must be able to stop within the 14 blocks after
    // the one running, so the speed settles at √(2·a·14·0.1) = √28 mm/s, under the 10 mm/s feed.
    let mut g = String::from("G1 F600\n");
    for i in 1..=2000 {
        g.push_str(&format!("X{:.1}\n", i as f64 * 0.1));
    }
    let e = estimate(&g, &settings(), None).unwrap();
    let v = 28f64.sqrt();
    let cruise = 200.0 / v;
    assert!(e.total_seconds > cruise, "{}", e.total_seconds);
    assert!(
        close(e.total_seconds, cruise, 0.01),
        "{} vs {cruise}",
        e.total_seconds
    );
    // With long moves the same path runs at the feed.
    let long = estimate("G1 X200 F600\n", &settings(), None).unwrap();
    assert!(long.total_seconds < 0.8 * e.total_seconds);
}

#[test]
fn arcs_are_cut_into_chords_like_grbl() {
    // Full circle, radius 10: GRBL cuts floor(0.5·2π·10 / √(0.002·(20 − 0.002))) = 157 chords.
    let e = estimate(
        "M4 S1000\nG0 X10 Y0\nG4 P0\nG2 X10 Y0 I-10 J0 F600\n",
        &settings(),
        None,
    )
    .unwrap();
    assert_eq!(e.moves, 1 + 157);
    let chord = 2.0 * 10.0 * (std::f64::consts::PI / 157.0).sin();
    // GRBL rotates the chord ends in single precision: the length agrees to float accuracy.
    assert!(close(e.cut_length_mm, 157.0 * chord, 1e-6));
    // The chords turn gently, so the arc runs at the feed: L/v plus one v/a for the ramps.
    let rapid = estimate("G0 X10 Y0\n", &settings(), None)
        .unwrap()
        .total_seconds;
    let arc = e.total_seconds - rapid;
    let expected = e.cut_length_mm / 10.0 + 10.0 / 10.0;
    assert!(close(arc, expected, 0.005), "{arc} vs {expected}");
    // R form: a quarter circle to (0, 10) from (10, 0) around the origin, counter-clockwise.
    let r = estimate("M3 S1\nG0 X10\nG3 X0 Y10 R10 F600\n", &settings(), None).unwrap();
    let bounds = r.bounds_mm.unwrap();
    assert!(bounds[1][0] <= 10.0 + 1e-9 && bounds[1][1] >= 10.0 - 1e-9);
    assert!(close(
        r.cut_length_mm,
        std::f64::consts::FRAC_PI_2 * 10.0,
        0.001
    ));
}

#[test]
fn spindle_changes_and_dwells_stop_the_machine() {
    let flowing = estimate("M4 S500\nG1 X50 F600\nX100\nM5\n", &settings(), None).unwrap();
    let stopped = estimate("M4 S500\nG1 X50 F600\nM3\nX100\nM5\n", &settings(), None).unwrap();
    assert!(stepped(flowing.total_seconds, 11.0));
    // The M3 waits for the first move to stop and for the steppers' hold; the final M5's hold
    // comes after the last step and is not part of the job.
    let moving = 2.0 * block_time(50.0, 0.0, 0.0, 10.0, 10.0);
    assert!(stepped(stopped.total_seconds - IDLE_LOCK, moving));
    assert!(close(stopped.stepper_lock_seconds, IDLE_LOCK, 1e-9));
    assert!(close(
        stopped.laser_on_seconds,
        stopped.total_seconds - IDLE_LOCK,
        1e-9
    ));
    let dwell = estimate("G1 X50 F600\nG4 P2.5\nX100\n", &settings(), None).unwrap();
    assert!(close(
        dwell.total_seconds,
        stopped.total_seconds + 2.5,
        1e-9
    ));
    assert!(close(dwell.dwell_seconds, 2.5, 1e-12));
    // With `$1=255` the steppers stay enabled and a sync costs nothing more than the stop.
    let mut unlocked = settings();
    unlocked.stepper_idle_lock_ms = 255;
    let e = estimate("M4 S500\nG1 X50 F600\nM3\nX100\nM5\n", &unlocked, None).unwrap();
    assert!(close(
        e.total_seconds,
        stopped.total_seconds - IDLE_LOCK,
        1e-9
    ));
    // GRBL dwells in whole 50 ms steps, rounding up.
    let odd = estimate("G4 P0.12\n", &settings(), None).unwrap();
    assert!(
        close(odd.dwell_seconds, 0.15, 1e-9),
        "{}",
        odd.dwell_seconds
    );
    // The laser is on only for feed moves with M3/M4 and S > 0.
    let e = estimate(
        "M4 S0\nG1 X10 F600\nS800\nX20\nG0 X0\nM5\n",
        &settings(),
        None,
    )
    .unwrap();
    assert!(e.laser_on_seconds > 0.0 && e.laser_on_seconds < e.cutting_seconds + e.travel_seconds);
    assert!(close(e.cut_length_mm, 10.0, 1e-9));
    assert!(close(e.travel_length_mm, 30.0, 1e-9));
}

#[test]
fn units_and_distance_modes() {
    let mm = estimate("G21 G90 G1 X25.4 F600\n", &settings(), None).unwrap();
    let inch = estimate("G20 G1 X1 F23.622047\n", &settings(), None).unwrap();
    assert!(close(mm.total_seconds, inch.total_seconds, 1e-6));
    let rel = estimate("G91 G1 X10 F600\nX10\nX10\n", &settings(), None).unwrap();
    assert!(close(rel.bounds_mm.unwrap()[1][0], 30.0, 1e-12));
    let inverse = estimate("G93 G1 X10 F6\n", &settings(), None).unwrap();
    // Inverse time: the move takes 1/6 min = 10 s at a constant 1 mm/s, plus 0.1 s of ramps.
    assert!(
        stepped(inverse.total_seconds, 10.1),
        "{}",
        inverse.total_seconds
    );
}

#[test]
fn a_slow_link_starves_the_planner_and_the_estimate_says_so() {
    // 0.02 mm steps of ~10 bytes at 115200 baud: ~1,100 lines/s carry only ~23 mm/s, while
    // the planner alone would run them at √(2·3000·14·0.02) ≈ 41 mm/s.
    let mut g = String::from("G1 F6000\n");
    for i in 1..=3000 {
        g.push_str(&format!("X{:.2} Y0\n", i as f64 * 0.02));
    }
    let mut s = settings();
    s.acceleration_mm_s2 = Axes {
        x: 3000.0,
        y: 3000.0,
        z: 3000.0,
    };
    let free = estimate(&g, &s, None).unwrap();
    let linked = estimate(&g, &s, Some(115200)).unwrap();
    let bytes = g.len() as f64;
    assert!(linked.total_seconds >= bytes / 11520.0 - 1e-9);
    assert!(linked.total_seconds > 1.5 * free.total_seconds);
    assert!(linked.starved_seconds > 0.0);
    assert_eq!(free.starved_seconds, 0.0);
}

#[test]
fn bad_lines_name_line_and_column_with_grbl_codes() {
    let e = estimate("G1 X1 F100\nG1 X2 Y3 Y4\n", &settings(), None).unwrap_err();
    assert_eq!((e.line, e.error.code), (2, 25));
    assert_eq!(e.error.column, 10);
    let e = parse_program("G1 X1\nG1 X-\n").unwrap_err();
    assert_eq!((e.line, e.error.code, e.error.column), (2, 2, 5));
    // A letter GRBL does not read is refused where the firmware's word loop meets it.
    let e = estimate("G1 Q5\n", &settings(), None).unwrap_err();
    assert_eq!((e.error.code, e.error.column), (20, 4));
    assert_eq!(parse_line("G1 X1 (open").unwrap_err().code, 1);
    assert_eq!(parse_line("#5=1").unwrap_err().code, 1);
    assert_eq!(
        parse_line(&format!("G1 X{}", "1".repeat(80)))
            .unwrap_err()
            .code,
        11
    );
    assert!(matches!(
        parse_line("  ; just a comment").unwrap(),
        Line::Empty
    ));
    assert!(matches!(parse_line("$H").unwrap(), Line::System(s) if s == "H"));
    let b = match parse_line("/g1x1.5 y-.25 (c) f300").unwrap() {
        Line::Block(b) => b,
        other => panic!("{other:?}"),
    };
    assert!(b.block_delete && b.g.contains(10));
    assert_eq!(
        (b.get(b'X'), b.get(b'Y'), b.get(b'F')),
        (Some(1.5), Some(-0.25), Some(300.0))
    );
    let e = estimate("G1 X5\n", &settings(), None).unwrap_err();
    assert_eq!(e.error.code, 22, "feed undefined");
    assert_eq!(
        estimate("G5 X1\n", &settings(), None)
            .unwrap_err()
            .error
            .code,
        20
    );
}

#[test]
fn a_real_settings_dump_is_read() {
    let mut s = settings();
    let text = std::fs::read_to_string("fixtures/grbl-1.1h-settings.txt").unwrap();
    s.apply_dump(&text, Path::new("fixtures/grbl-1.1h-settings.txt"))
        .unwrap();
    assert_eq!(s.max_rate_mm_min.x, 6000.0);
    assert_eq!(s.acceleration_mm_s2.y, 1000.0);
    assert_eq!(s.acceleration_mm_s2.z, 10.0);
    assert!(s.laser_mode);
    let e = s
        .apply_dump("$110=fast\n", Path::new("bad.txt"))
        .unwrap_err();
    assert!(e.to_string().contains("bad.txt: line 1"), "{e}");
}

#[test]
fn a_machines_terminal_capture_is_read() {
    // A real Grbl 1.1h machine's `$$` with its banner and the command echo.
    let path = Path::new("fixtures/grbl-1.1h-terminal-capture.txt");
    let mut s = settings();
    s.apply_dump(&std::fs::read_to_string(path).unwrap(), path)
        .unwrap();
    assert_eq!(s.max_rate_mm_min.x, 1000.0);
    assert_eq!(s.max_rate_mm_min.y, 800.0);
    assert_eq!(s.acceleration_mm_s2.x, 10.0);
    assert!(!s.laser_mode);
    // With 10 mm/s² a 100 mm move at 600 mm/min (10 mm/s) accelerates for 1 s each end:
    // 5 mm + 5 mm, 90 mm at cruise (9 s), 11 s in all.
    let e = estimate("G21 G90\nG1 X100 F600\n", &s, None).unwrap();
    assert!(stepped(e.total_seconds, 11.0), "{}", e.total_seconds);
}

proptest! {
    #[test]
    fn parser_never_panics_on_bytes(bytes in prop::collection::vec(any::<u8>(), 0..120)) {
        let text = String::from_utf8_lossy(&bytes);
        let _ = parse_line(&text);
        let _ = estimate(&text, &settings(), Some(115200));
    }

    #[test]
    fn parser_never_panics_on_mutated_gcode(
        pos in 0usize..40, byte in any::<u8>(), cut in 0usize..40
    ) {
        let mut line: Vec<u8> = b"G2 X10.5 Y-3.25 I5 J0 F1200 S800 (arc) ; done".to_vec();
        let p = pos.min(line.len() - 1);
        line[p] = byte;
        line.truncate(cut.max(p + 1).min(line.len()));
        let text = String::from_utf8_lossy(&line);
        let _ = parse_line(&text);
        let _ = estimate(&text, &settings(), None);
    }
}
