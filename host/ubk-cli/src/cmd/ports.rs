//! `ubk ports`: the serial ports this machine lists.

/// Arguments of `ubk ports`.
#[derive(clap::Args)]
pub struct Args {}

/// Lists the ports (ptys are never listed; `ubk simulate` prints its own).
pub fn run(_args: Args) -> anyhow::Result<()> {
    let ports = ubk_host::serial::available_ports();
    if ports.is_empty() {
        println!(
            "no serial ports found (virtual boards: run `ubk simulate`, it prints their paths)"
        );
    }
    for p in ports {
        println!("{p}");
    }
    Ok(())
}
