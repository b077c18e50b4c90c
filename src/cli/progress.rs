//! Progress bars that degrade to plain lines without a terminal and vanish under `--json`.

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

pub struct Progress {
    bar: ProgressBar,
    plain: bool,
    /// What the bar counts (`steps`, `epochs`); `None` for a spinner.
    unit: Option<String>,
}

impl Progress {
    pub fn new(len: u64, unit: &str, quiet: bool) -> Self {
        let bar = ProgressBar::new(len);
        if let Ok(style) = ProgressStyle::with_template(&format!(
            "{{elapsed_precise}} [{{bar:30}}] {{human_pos}}/{{human_len}} {unit}  {{msg}}"
        )) {
            bar.set_style(style.progress_chars("=> "));
        }
        Self::wrap(bar, quiet, Some(unit.to_string()))
    }
    pub fn spinner(quiet: bool) -> Self {
        let bar = ProgressBar::new_spinner();
        if let Ok(style) = ProgressStyle::with_template("{elapsed_precise} {spinner} {msg}") {
            bar.set_style(style);
        }
        bar.enable_steady_tick(std::time::Duration::from_millis(200));
        Self::wrap(bar, quiet, None)
    }
    /// Without a terminal (logs, CI) the bar is invisible: it prints one line per update
    /// instead, unless `quiet` (`--json`) silences it.
    fn wrap(bar: ProgressBar, quiet: bool, unit: Option<String>) -> Self {
        if quiet {
            bar.set_draw_target(ProgressDrawTarget::hidden());
        }
        let plain = bar.is_hidden() && !quiet;
        Self { bar, plain, unit }
    }
    /// Moves the bar to `pos` with `msg`; a plain line reads `pos unit | msg`.
    pub fn update(&self, pos: u64, msg: &str) {
        self.bar.set_position(pos);
        if self.plain {
            match &self.unit {
                Some(unit) => eprintln!("{pos} {unit} | {msg}"),
                None => eprintln!("{msg}"),
            }
        }
        self.bar.set_message(msg.to_string());
    }
    pub fn message(&self, msg: &str) {
        if self.plain {
            eprintln!("{msg}");
        }
        self.bar.set_message(msg.to_string());
    }
    pub fn finish(&self) {
        self.bar.finish_and_clear();
    }
    /// Ends the bar and leaves its last line on the terminal.
    pub fn finish_visible(&self) {
        self.bar.finish();
    }
}
