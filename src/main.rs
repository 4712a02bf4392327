//! The `sld` binary: argument parsing and one small function per subcommand; everything it
//! does is a library call.

mod cli;

fn main() -> std::process::ExitCode {
    cli::main()
}
