//! The summary `ros2 bag info` prints, for a bag's metadata.

use std::fmt::Write as _;

use crate::metadata::BagMetadata;

const PAD: &str = "                   ";

/// A byte count as `ros2 bag info` prints it (B, KiB, MiB, GiB).
pub fn human_size(bytes: u64) -> String {
    let units = ["B", "KiB", "MiB", "GiB", "TiB"];
    let mut value = bytes as f64;
    let mut unit = 0;
    while value >= 1024.0 && unit + 1 < units.len() {
        value /= 1024.0;
        unit += 1;
    }
    if unit == 0 {
        format!("{bytes} B")
    } else {
        format!("{value:.1} {}", units[unit])
    }
}

/// Days since 1970-01-01 to (year, month, day), proleptic Gregorian.
fn civil_from_days(days: i64) -> (i64, u32, u32) {
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let month = if mp < 10 { mp + 3 } else { mp - 9 } as u32;
    let year = yoe + era * 400 + i64::from(month <= 2);
    (year, month, day)
}

/// A time in ns since the epoch as UTC (year, month, day, hour, minute, second).
pub fn utc_datetime(ns: u64) -> (i64, u32, u32, u32, u32, u32) {
    let secs = (ns / 1_000_000_000) as i64;
    let (year, month, day) = civil_from_days(secs.div_euclid(86_400));
    let sod = secs.rem_euclid(86_400) as u32;
    (year, month, day, sod / 3600, sod % 3600 / 60, sod % 60)
}

/// A time in ns since the epoch as `ros2 bag info` prints it (in UTC).
pub fn format_time(ns: u64) -> String {
    let secs = ns / 1_000_000_000;
    let nanos = ns % 1_000_000_000;
    let (year, month, day, h, m, s) = utc_datetime(ns);
    let months = ["Jan", "Feb", "Mar", "Apr", "May", "Jun", "Jul", "Aug", "Sep", "Oct", "Nov", "Dec"];
    format!("{} {day:02} {year} {h:02}:{m:02}:{s:02}.{nanos:09} ({secs}.{nanos:09})", months[(month - 1) as usize])
}

/// The text of `ros2 bag info` for a bag of `size_bytes` bytes on disk.
pub fn info_text(m: &BagMetadata, size_bytes: u64) -> String {
    let mut out = String::from("\n");
    let _ = write!(out, "Files:             ");
    for (i, f) in m.relative_file_paths.iter().enumerate() {
        if i > 0 {
            let _ = write!(out, "\n{PAD}");
        }
        out.push_str(f);
    }
    let _ = writeln!(out);
    let _ = writeln!(out, "Bag size:          {}", human_size(size_bytes));
    let _ = writeln!(out, "Storage id:        {}", m.storage_identifier);
    let _ = writeln!(out, "ROS Distro:        {}", m.ros_distro);
    let _ = writeln!(out, "Duration:          {}.{:09}s", m.duration_ns / 1_000_000_000, m.duration_ns % 1_000_000_000);
    let _ = writeln!(out, "Start:             {}", format_time(m.starting_time_ns));
    let _ = writeln!(out, "End:               {}", format_time(m.starting_time_ns + m.duration_ns));
    let _ = writeln!(out, "Messages:          {}", m.message_count);
    let _ = write!(out, "Topic information: ");
    for (i, t) in m.topics_with_message_count.iter().enumerate() {
        if i > 0 {
            out.push_str(PAD);
        }
        let _ = writeln!(
            out,
            "Topic: {} | Type: {} | Count: {} | Serialization Format: {}",
            t.topic_metadata.name, t.topic_metadata.type_name, t.message_count, t.topic_metadata.serialization_format
        );
    }
    if m.topics_with_message_count.is_empty() {
        out.push('\n');
    }
    let _ = writeln!(out, "Services:          0");
    let _ = writeln!(out, "Service information: ");
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn times_print_as_ros2_bag_info_does() {
        assert_eq!(format_time(0), "Jan 01 1970 00:00:00.000000000 (0.000000000)");
        assert_eq!(format_time(1_729_066_648_591_385_389), "Oct 16 2024 08:17:28.591385389 (1729066648.591385389)");
    }

    #[test]
    fn sizes_use_binary_units() {
        assert_eq!(human_size(512), "512 B");
        assert_eq!(human_size(17_000), "16.6 KiB");
    }
}
