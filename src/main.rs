fn main() -> std::process::ExitCode {
    simtwin::cli::main()
}
