//! Assembling frames into a video with ffmpeg (libx264, yuv420p), or saying how to.

use crate::error::{Error, Result};
use std::path::Path;
use std::process::Command;

/// The ffmpeg command that turns `frames/frame_%06d.png` into `video`.
pub fn command(frames: &Path, fps: f64, video: &Path) -> Vec<String> {
    vec![
        "ffmpeg".into(),
        "-y".into(),
        "-loglevel".into(),
        "error".into(),
        "-framerate".into(),
        format!("{fps}"),
        "-i".into(),
        frames.join("frame_%06d.png").display().to_string(),
        "-c:v".into(),
        "libx264".into(),
        "-pix_fmt".into(),
        "yuv420p".into(),
        video.display().to_string(),
    ]
}

/// Shell form of a command, quoted where needed.
pub fn shell_line(args: &[String]) -> String {
    args.iter()
        .map(|a| {
            if a.chars()
                .all(|c| c.is_ascii_alphanumeric() || "-_./%:=".contains(c))
            {
                a.clone()
            } else {
                format!("'{}'", a.replace('\'', r"'\''"))
            }
        })
        .collect::<Vec<_>>()
        .join(" ")
}

/// What happened to the video.
#[derive(Debug, Clone, PartialEq)]
pub enum Assembled {
    Written,
    /// ffmpeg is not installed: the command to run by hand.
    NoFfmpeg(String),
}

/// Runs ffmpeg; the video is written to a temporary name and renamed.
pub fn assemble(frames: &Path, fps: f64, video: &Path) -> Result<Assembled> {
    let ext = video
        .extension()
        .and_then(|e| e.to_str())
        .unwrap_or("mp4")
        .to_string();
    let name = video
        .file_name()
        .and_then(|n| n.to_str())
        .unwrap_or("video");
    let tmp = video.with_file_name(format!(".{name}.tmp{}.{ext}", std::process::id()));
    let args = command(frames, fps, &tmp);
    let wanted = shell_line(&command(frames, fps, video));
    let out = match Command::new(&args[0]).args(&args[1..]).output() {
        Ok(o) => o,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            return Ok(Assembled::NoFfmpeg(wanted));
        }
        Err(e) => return Err(Error::run(format!("cannot run ffmpeg: {e}"))),
    };
    if !out.status.success() {
        let _ = std::fs::remove_file(&tmp);
        return Err(Error::run(format!(
            "ffmpeg failed ({}): {}\ncommand: {wanted}",
            out.status,
            String::from_utf8_lossy(&out.stderr).trim()
        )));
    }
    std::fs::rename(&tmp, video).map_err(|e| Error::output_io(video, e))?;
    Ok(Assembled::Written)
}
