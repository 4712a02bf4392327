//! Machine profiles: the shipped ones load, and every kind of mistake names its file and field.

use std::path::Path;

use sld::machine::{Kind, Profile, ProfileError};

#[test]
fn every_shipped_profile_loads_and_is_listed() {
    let mut on_disk: Vec<String> = std::fs::read_dir("machines")
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .map(|p| p.file_stem().unwrap().to_string_lossy().into_owned())
        .collect();
    on_disk.sort();
    let mut builtin: Vec<String> = Profile::builtin_names().map(String::from).collect();
    builtin.sort();
    assert_eq!(
        on_disk, builtin,
        "machines/ and the compiled-in list differ"
    );
    for name in &builtin {
        let by_name = Profile::load(name).unwrap();
        let by_path = Profile::load(&format!("machines/{name}.toml")).unwrap();
        assert_eq!(by_name, by_path);
        assert_eq!(&by_name.name, name, "profile name matches its file");
    }
    let kinds: Vec<Kind> = Profile::builtin().iter().map(|p| p.kind).collect();
    assert!(kinds.iter().filter(|&&k| k == Kind::Laser).count() >= 3);
    assert!(kinds.iter().filter(|&&k| k == Kind::Embroidery).count() >= 3);
    assert!(kinds.iter().filter(|&&k| k == Kind::Wire).count() >= 2);
    let generic = Profile::load("generic-grbl-laser").unwrap();
    let g = generic.grbl.unwrap();
    assert_eq!(g.max_rate_mm_min.x, 500.0);
    assert_eq!(g.acceleration_mm_s2.y, 10.0);
    assert_eq!(g.junction_deviation_mm, 0.01);
    assert_eq!(g.rx_buffer_bytes, 128);
}

fn error_for(text: &str) -> String {
    match Profile::from_toml(text, Path::new("machines/bad.toml")) {
        Ok(_) => panic!("accepted:\n{text}"),
        Err(e) => {
            let s = e.to_string();
            assert!(s.starts_with("machines/bad.toml"), "{s}");
            s
        }
    }
}

#[test]
fn mistakes_name_the_file_and_the_field() {
    let good = std::fs::read_to_string("machines/generic-grbl-laser.toml").unwrap();
    assert!(Profile::from_toml(&good, Path::new("x.toml")).is_ok());

    let e = error_for(&good.replace("junction_deviation_mm = 0.010\n", ""));
    assert!(
        e.contains("grbl") && e.contains("junction_deviation_mm"),
        "{e}"
    );

    let e = error_for(&good.replace("baud = 115200", "baud = \"fast\""));
    assert!(e.contains("grbl.baud"), "{e}");

    let e = error_for(&good.replace("x = 10.0, y = 10.0", "x = -10.0, y = 10.0"));
    assert!(
        e.contains("grbl.acceleration_mm_s2.x") && e.contains("positive"),
        "{e}"
    );

    let e = error_for(&good.replace("laser_mode = true", "laser_mode = true\nturbo = 1"));
    assert!(e.contains("turbo"), "{e}");

    let e = error_for(&good.replace("kind = \"laser\"", "kind = \"plasma\""));
    assert!(e.contains("kind"), "{e}");

    let e = error_for(&good.replace("power_percent = 50.0", "power_percent = 150.0"));
    assert!(e.contains("laser.power_percent"), "{e}");

    let no_laser: String = good.split("[laser]").next().unwrap().to_string();
    let e = error_for(&no_laser);
    assert!(e.contains("`laser`") && e.contains("missing"), "{e}");

    let e = error_for(&good.replace("park_mm = [0.0, 0.0]", "park_mm = [0.0, 900.0]"));
    assert!(e.contains("laser.park_mm[1]"), "{e}");

    let e = error_for("name = \"x\"\nkind = [");
    assert!(!e.is_empty());

    let wire = std::fs::read_to_string("machines/diy-grbl-bender.toml").unwrap();
    let e = error_for(&wire.replace("feed = \"X\"", "feed = \"Q\""));
    assert!(e.contains("wire.axes.feed"), "{e}");

    let emb = std::fs::read_to_string("machines/brother-se600.toml").unwrap();
    let e = error_for(&emb.replace(
        "formats = [\"pes\", \"dst\"]",
        "formats = [\"pes\", \"jef\"]",
    ));
    assert!(e.contains("embroidery.formats[1]"), "{e}");
    let e = error_for(&emb.replace("width_mm = 100.0", "width_mm = 0.0"));
    assert!(e.contains("embroidery.hoops[0].width_mm"), "{e}");
}

#[test]
fn unknown_names_and_missing_files_are_clear() {
    assert!(matches!(
        Profile::load("no-such-machine"),
        Err(ProfileError::Unknown(_))
    ));
    let e = Profile::load("/nonexistent/m.toml")
        .unwrap_err()
        .to_string();
    assert!(e.contains("/nonexistent/m.toml"), "{e}");
}
