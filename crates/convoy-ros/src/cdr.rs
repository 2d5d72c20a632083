//! CDR payloads as they travel in DDS samples and rest in bags: a 4-byte
//! encapsulation header (CDR little endian, `00 01 00 00`) and the message in
//! plain CDR.

use serde::{de::DeserializeOwned, Serialize};

use crate::{Result, RosError};

/// The encapsulation header of CDR little endian.
pub const CDR_LE_HEADER: [u8; 4] = [0x00, 0x01, 0x00, 0x00];
/// The encapsulation header of CDR big endian.
pub const CDR_BE_HEADER: [u8; 4] = [0x00, 0x00, 0x00, 0x00];

/// A message as a serialized payload, little endian.
pub fn encode<M: Serialize>(message: &M) -> Result<Vec<u8>> {
    let body = cdr_encoding::to_vec::<M, byteorder::LittleEndian>(message)
        .map_err(|e| RosError::Cdr(format!("serializing: {e}")))?;
    let mut out = Vec::with_capacity(4 + body.len());
    out.extend_from_slice(&CDR_LE_HEADER);
    out.extend_from_slice(&body);
    Ok(out)
}

/// A message from a serialized payload of either byte order.
pub fn decode<M: DeserializeOwned>(payload: &[u8]) -> Result<M> {
    let (header, body) =
        payload.split_at_checked(4).ok_or_else(|| RosError::Cdr("payload shorter than its header".into()))?;
    let decoded = match header[..2] {
        [0x00, 0x01] => cdr_encoding::from_bytes::<M, byteorder::LittleEndian>(body),
        [0x00, 0x00] => cdr_encoding::from_bytes::<M, byteorder::BigEndian>(body),
        _ => return Err(RosError::Cdr(format!("unsupported encapsulation {:02x}{:02x}", header[0], header[1]))),
    };
    decoded.map(|(m, _)| m).map_err(|e| RosError::Cdr(format!("deserializing: {e}")))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msg::{Odometry, Time, Twist};
    use convoy_core::{Command, Pose};

    #[test]
    fn messages_round_trip_with_their_header() {
        let twist = Twist::from_command(Command::new(0.5, -0.25));
        let bytes = encode(&twist).expect("encodes");
        assert_eq!(&bytes[..4], &CDR_LE_HEADER);
        assert_eq!(bytes.len(), 4 + 48);
        assert_eq!(decode::<Twist>(&bytes).expect("decodes"), twist);
        let odom = Odometry::from_state(2, &Pose::new(1.0, -2.0, 0.5), Command::new(0.3, 0.1), Time::from_nanos(7));
        assert_eq!(decode::<Odometry>(&encode(&odom).expect("encodes")).expect("decodes"), odom);
    }

    #[test]
    fn short_or_foreign_payloads_are_errors() {
        assert!(decode::<Twist>(&[0, 1]).is_err());
        assert!(decode::<Twist>(&[0, 1, 0, 0, 1, 2]).is_err());
        assert!(decode::<Twist>(&[0x00, 0x07, 0, 0]).is_err());
    }
}
