//! `sld ports`: the serial ports the system knows, with USB details where there are some.

use serialport::SerialPortType;

#[derive(Debug, clap::Args)]
pub struct Args {}

pub fn run(_ctx: &super::Context, _args: Args) -> anyhow::Result<()> {
    // Without libudev, serialport scans sysfs and panics when it is missing (some containers).
    if cfg!(target_os = "linux") && !std::path::Path::new("/sys/class/tty").is_dir() {
        anyhow::bail!("cannot list serial ports: /sys/class/tty is not mounted");
    }
    let ports = serialport::available_ports()
        .map_err(|e| anyhow::anyhow!("cannot list serial ports: {e}"))?;
    if ports.is_empty() {
        println!("no serial ports found (a USB laser shows up as /dev/ttyUSB* or /dev/ttyACM*)");
    }
    for p in ports {
        let kind = match p.port_type {
            SerialPortType::UsbPort(u) => {
                let mut s = format!("USB {:04x}:{:04x}", u.vid, u.pid);
                for part in [
                    u.manufacturer,
                    u.product,
                    u.serial_number.map(|n| format!("serial {n}")),
                ]
                .into_iter()
                .flatten()
                {
                    s.push_str(", ");
                    s.push_str(&part);
                }
                s
            }
            SerialPortType::PciPort => "PCI".into(),
            SerialPortType::BluetoothPort => "Bluetooth".into(),
            SerialPortType::Unknown => "unknown type".into(),
        };
        println!("{}  {kind}", p.port_name);
    }
    Ok(())
}
