//! The `magops` binary: parse the command line and hand over to the library.
fn main() -> std::process::ExitCode {
    magops::cli::main()
}
