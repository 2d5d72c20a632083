//! trajectory.csv: every robot's pose and command at each sample set, a row
//! a robot, as `convoy sim` and `convoy launch --out` write it and
//! `convoy analyze` reads it back.
//!
//! ```
//! use convoy_core::{Command, Pose, RobotSample};
//! use convoy_report::trajectory_csv;
//!
//! let mut text = Vec::new();
//! trajectory_csv::write_header(&mut text)?;
//! let sample = RobotSample { pose: Pose::new(1.0, 2.0, 0.5), command: Command::new(0.8, 0.1), saturated: false };
//! trajectory_csv::write_set(&mut text, 0.25, &[sample])?;
//! let text = String::from_utf8(text)?;
//! assert_eq!(text, "t,robot,x,y,theta,v,omega\n0.250000,0,1,2,0.5,0.8,0.1\n");
//! let row = text.lines().nth(1).unwrap();
//! assert_eq!(trajectory_csv::parse_row(row), Ok([0.25, 0.0, 1.0, 2.0, 0.5, 0.8, 0.1]));
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use convoy_core::RobotSample;
use std::io::Write;

/// The file's first line.
pub const HEADER: &str = "t,robot,x,y,theta,v,omega";

/// Writes the header line.
pub fn write_header(w: &mut impl Write) -> std::io::Result<()> {
    writeln!(w, "{HEADER}")
}

/// Writes one set, robot by robot: the time (microseconds), the robot's
/// index, its pose and the command it moved on, each as Rust prints it (the
/// shortest text that reads back to the same number).
pub fn write_set(w: &mut impl Write, t_secs: f64, set: &[RobotSample]) -> std::io::Result<()> {
    for (i, s) in set.iter().enumerate() {
        writeln!(
            w,
            "{t_secs:.6},{i},{},{},{},{},{}",
            s.pose.x_m, s.pose.y_m, s.pose.theta_rad, s.command.v_mps, s.command.omega_radps
        )?;
    }
    Ok(())
}

/// A row's seven numbers (t, robot, x, y, θ, v, ω), or the field (from 1)
/// that is missing or no number. A non-finite number parses: the reader
/// decides what to do with it.
pub fn parse_row(line: &str) -> Result<[f64; 7], usize> {
    let mut fields = line.split(',');
    let mut row = [0.0; 7];
    for (j, value) in row.iter_mut().enumerate() {
        *value = fields.next().and_then(|f| f.trim().parse::<f64>().ok()).ok_or(j + 1)?;
    }
    Ok(row)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_row_short_of_fields_or_with_a_word_names_the_field() {
        assert_eq!(parse_row("0.1,0,1,2"), Err(5));
        assert_eq!(parse_row("0.1,zero,1,2,3,4,5"), Err(2));
        assert!(parse_row("0.1,0,NaN,2,3,4,5").unwrap()[2].is_nan());
    }
}
