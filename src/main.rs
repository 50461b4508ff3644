use clap::Parser;

fn main() {
    let cli = freshet::cli::Cli::parse();
    let runtime_dir = private_runtime_dir();
    let code = match freshet::commands::dispatch(cli) {
        Ok(()) => 0,
        Err(e) => {
            eprintln!("error: {e}");
            e.exit_code()
        }
    };
    drop(runtime_dir);
    std::process::exit(code);
}

/// Mesa's drivers (lavapipe, llvmpipe) print "XDG_RUNTIME_DIR is invalid or not set in the
/// environment" on every instance where the variable does not name a directory, as in a fresh
/// SSH, container or cron session. Such a process gets a private one (mode 0700, removed at
/// exit), so the README's commands and the logs stay free of it.
fn private_runtime_dir() -> Option<tempfile::TempDir> {
    let given = std::env::var_os("XDG_RUNTIME_DIR");
    if given.is_some_and(|d| std::path::Path::new(&d).is_dir()) {
        return None;
    }
    // tempfile creates its directories with mode 0700 on Unix.
    let dir = tempfile::Builder::new()
        .prefix("freshet-runtime-")
        .tempdir()
        .ok()?;
    std::env::set_var("XDG_RUNTIME_DIR", dir.path());
    Some(dir)
}
