use clap::Parser;

fn main() {
    let cli = freshet::cli::Cli::parse();
    if let Err(e) = freshet::commands::dispatch(cli) {
        eprintln!("error: {e}");
        std::process::exit(e.exit_code());
    }
}
