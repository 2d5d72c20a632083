//! SROS2 keystores for a convoy: [`create`] makes one from a convoy's size
//! and domain (least-privilege grants from [`policy`]), [`check`] and
//! [`check_enclave`] validate one, naming the file that is wrong.
//!
//! The layout is SROS2's, so `ros2 security create_enclave` of a full ROS 2
//! install adds enclaves to the same keystore:
//!
//! ```text
//! DIR/public/ca.cert.pem           the CA (identity and permissions alike)
//! DIR/public/identity_ca.cert.pem  -> ca.cert.pem
//! DIR/public/permissions_ca.cert.pem -> ca.cert.pem
//! DIR/private/ca.key.pem           its key (keep it off the robots)
//! DIR/private/identity_ca.key.pem  -> ca.key.pem
//! DIR/private/permissions_ca.key.pem -> ca.key.pem
//! DIR/enclaves/governance.xml, governance.p7s
//! DIR/enclaves/convoy/<node>/      cert.pem key.pem identity_ca.cert.pem
//!                                  permissions_ca.cert.pem governance.p7s
//!                                  permissions.xml permissions.p7s
//! ```

#![deny(missing_docs)]

pub mod grant;
pub mod pki;
pub mod policy;
pub mod xml;

use convoy_names::{enclave_dir, ENCLAVE_FILES};
use std::path::{Path, PathBuf};
use thiserror::Error;

/// What can go wrong with a keystore.
#[derive(Debug, Error)]
pub enum Error {
    /// A file could not be read or written.
    #[error("{}: {source}", file.display())]
    Io {
        /// The file.
        file: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// A file is there but wrong.
    #[error("{}: {reason}", file.display())]
    Invalid {
        /// The file.
        file: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// OpenSSL refused an operation.
    #[error("OpenSSL could not make {what}: {reason}")]
    Ssl {
        /// What.
        what: String,
        /// Why.
        reason: String,
    },
    /// Creating over an existing keystore.
    #[error("{}: already a keystore (remove it, or create elsewhere)", dir.display())]
    Exists {
        /// The directory.
        dir: PathBuf,
    },
}

/// The crate's result.
pub type Result<T> = std::result::Result<T, Error>;

fn read(file: &Path) -> Result<Vec<u8>> {
    std::fs::read(file).map_err(|source| Error::Io { file: file.to_path_buf(), source })
}

fn write(file: &Path, bytes: &[u8]) -> Result<()> {
    if let Some(dir) = file.parent() {
        std::fs::create_dir_all(dir).map_err(|source| Error::Io { file: dir.to_path_buf(), source })?;
    }
    std::fs::write(file, bytes).map_err(|source| Error::Io { file: file.to_path_buf(), source })
}

fn private(file: &Path, bytes: &[u8]) -> Result<()> {
    write(file, bytes)?;
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(file, std::fs::Permissions::from_mode(0o600))
        .map_err(|source| Error::Io { file: file.to_path_buf(), source })
}

fn link(dir: &Path, name: &str, target: &str) -> Result<()> {
    let at = dir.join(name);
    std::os::unix::fs::symlink(target, &at).map_err(|source| Error::Io { file: at, source })
}

fn pem(what: &str, r: std::result::Result<Vec<u8>, openssl::error::ErrorStack>) -> Result<Vec<u8>> {
    r.map_err(|e| Error::Ssl { what: what.into(), reason: e.to_string() })
}

/// What to create.
#[derive(Debug, Clone)]
pub struct Plan {
    /// The convoy's robots, the leader included.
    pub robots: usize,
    /// The DDS domain the permissions and governance allow.
    pub domain_id: u16,
    /// How long the CA and the identities are valid, days.
    pub valid_days: u32,
    /// Whether the governance signs whole RTPS messages (SROS2's default),
    /// on top of the encrypted submessages.
    pub rtps_sign: bool,
    /// The followers (beyond R₁) that also read the convoy leader's
    /// odometry: those under the leader–predecessor topology.
    pub hear_convoy_leader: Vec<usize>,
    /// What the recorder and the player may touch.
    pub bags: policy::BagAccess,
}

/// Makes the keystore `dir` (which must not hold one) for `plan`: a CA,
/// the governance, and one enclave per [`policy::grants`]; returns the
/// enclaves made.
pub fn create(dir: &Path, plan: &Plan) -> Result<Vec<String>> {
    if dir.join("public").exists() || dir.join("enclaves").exists() {
        return Err(Error::Exists { dir: dir.to_path_buf() });
    }
    let period = pki::Period::from_now_days(plan.valid_days);
    let ca = pki::new_ca("convoy keystore CA", period)?;
    let ca_pem = pem("the CA certificate", ca.cert.to_pem())?;
    write(&dir.join("public/ca.cert.pem"), &ca_pem)?;
    link(&dir.join("public"), "identity_ca.cert.pem", "ca.cert.pem")?;
    link(&dir.join("public"), "permissions_ca.cert.pem", "ca.cert.pem")?;
    private(&dir.join("private/ca.key.pem"), &pem("the CA key", ca.key.private_key_to_pem_pkcs8())?)?;
    link(&dir.join("private"), "identity_ca.key.pem", "ca.key.pem")?;
    link(&dir.join("private"), "permissions_ca.key.pem", "ca.key.pem")?;
    let governance = xml::governance(plan.domain_id, plan.rtps_sign);
    let governance_p7s = pki::sign(&ca, &governance)?;
    write(&dir.join("enclaves/governance.xml"), governance.as_bytes())?;
    write(&dir.join("enclaves/governance.p7s"), &governance_p7s)?;
    let validity = xml::Validity { not_before: iso(period.not_before_unix), not_after: iso(period.not_after_unix) };
    let mut made = Vec::new();
    for (k, grant) in policy::grants(plan.robots, &plan.hear_convoy_leader, &plan.bags).iter().enumerate() {
        let at = enclave_dir(dir, &grant.enclave);
        let (cert, key) = pki::issue(&ca, &grant.enclave, period, k as u32 + 2)?;
        write(&at.join("cert.pem"), &pem("a certificate", cert.to_pem())?)?;
        private(&at.join("key.pem"), &pem("a key", key.private_key_to_pem_pkcs8())?)?;
        write(&at.join("identity_ca.cert.pem"), &ca_pem)?;
        write(&at.join("permissions_ca.cert.pem"), &ca_pem)?;
        write(&at.join("governance.p7s"), &governance_p7s)?;
        let permissions = xml::permissions(grant, plan.domain_id, &validity);
        write(&at.join("permissions.xml"), permissions.as_bytes())?;
        write(&at.join("permissions.p7s"), &pki::sign(&ca, &permissions)?)?;
        made.push(grant.enclave.clone());
    }
    Ok(made)
}

/// `YYYY-MM-DDThh:mm:ss` of Unix seconds (UTC), as permissions write validity.
pub fn iso(unix: i64) -> String {
    let (days, secs) = (unix.div_euclid(86_400), unix.rem_euclid(86_400));
    // Civil from days (Howard Hinnant's algorithm).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!("{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}", secs / 3600, secs / 60 % 60, secs % 60)
}

/// Validates the enclave in `dir` as RustDDS will at start-up, and where
/// it does not (certificates' validity): every file present; the certificate
/// issued by the identity CA, valid now, and matching the key; governance
/// and permissions signed with the permissions CA's own key and unaltered; a
/// grant whose subject is the certificate's, compared as a distinguished
/// name, valid now. Returns the enclave's subject (`/convoy/plant`).
pub fn check_enclave(dir: &Path) -> Result<String> {
    for f in ENCLAVE_FILES {
        let p = dir.join(f);
        if !p.is_file() {
            return Err(Error::Invalid { file: p, reason: "missing".into() });
        }
    }
    let identity_ca = pki::read_cert(&dir.join("identity_ca.cert.pem"))?;
    let permissions_ca = pki::read_cert(&dir.join("permissions_ca.cert.pem"))?;
    let cert_file = dir.join("cert.pem");
    let cert = pki::read_cert(&cert_file)?;
    pki::verify_certificate(&identity_ca, &cert, &cert_file)?;
    let key_file = dir.join("key.pem");
    let key = pki::read_key(&key_file)?;
    let matches = cert.public_key().map(|p| p.public_eq(&key)).unwrap_or(false);
    if !matches {
        return Err(Error::Invalid { file: key_file, reason: "this key is not the one cert.pem certifies".into() });
    }
    let invalid = |file: &Path| {
        let file = file.to_path_buf();
        move |reason: String| Error::Invalid { file, reason }
    };
    let subject = pki::common_name(&cert).ok_or_else(|| invalid(&cert_file)("no common name in its subject".into()))?;
    let subject_dn = grant::Dn::of_certificate(cert.subject_name())
        .ok_or_else(|| invalid(&cert_file)("its subject has a value that is not text".into()))?;
    let governance_file = dir.join("governance.p7s");
    pki::verify_signed(&permissions_ca, &read(&governance_file)?, &governance_file)?;
    let permissions_file = dir.join("permissions.p7s");
    let permissions = pki::verify_signed(&permissions_ca, &read(&permissions_file)?, &permissions_file)?;
    let grants = grant::grants(&permissions).map_err(invalid(&permissions_file))?;
    let now = iso(std::time::SystemTime::UNIX_EPOCH.elapsed().map_or(0, |d| d.as_secs() as i64));
    grant::grant_for(&grants, &subject_dn, &now).map_err(invalid(&permissions_file))?;
    Ok(subject)
}

/// Validates the keystore `dir`: its CA and every enclave in it
/// ([`check_enclave`]); returns each enclave's path in the keystore.
pub fn check(dir: &Path) -> Result<Vec<String>> {
    for f in ["public/identity_ca.cert.pem", "public/permissions_ca.cert.pem", "enclaves/governance.p7s"] {
        let p = dir.join(f);
        if !p.is_file() {
            return Err(Error::Invalid { file: p, reason: "missing: not an SROS2 keystore".into() });
        }
    }
    let root = dir.join("enclaves");
    let mut found = Vec::new();
    let mut stack = vec![root.clone()];
    while let Some(d) = stack.pop() {
        let entries = std::fs::read_dir(&d).map_err(|source| Error::Io { file: d.clone(), source })?;
        for entry in entries.flatten() {
            let p = entry.path();
            if p.is_dir() {
                stack.push(p);
            }
        }
        if d.join("cert.pem").exists() || d.join("permissions.p7s").exists() {
            check_enclave(&d)?;
            found.push(format!("/{}", d.strip_prefix(&root).unwrap_or(&d).display()));
        }
    }
    found.sort();
    Ok(found)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Gives the enclave in `dir` a new identity for `subject` from `ca`, valid over `period`.
    fn reissue(ca: &pki::Ca, dir: &Path, subject: &str, period: pki::Period) {
        let (cert, key) = pki::issue(ca, subject, period, 99).expect("issued");
        std::fs::write(dir.join("cert.pem"), cert.to_pem().expect("pem")).expect("w");
        std::fs::write(dir.join("key.pem"), key.private_key_to_pem_pkcs8().expect("pem")).expect("w");
    }

    #[test]
    fn iso_dates() {
        assert_eq!(iso(0), "1970-01-01T00:00:00");
        assert_eq!(iso(1_781_481_600 + 3_661), "2026-06-15T01:01:01");
    }

    #[test]
    fn a_created_keystore_checks_and_each_kind_of_damage_is_named() {
        let d = tempfile::tempdir().expect("tmp");
        let ks = d.path().join("ks");
        let plan = Plan {
            robots: 3,
            domain_id: 5,
            valid_days: 30,
            rtps_sign: true,
            hear_convoy_leader: Vec::new(),
            bags: Default::default(),
        };
        let made = create(&ks, &plan).expect("created");
        assert!(made.contains(&"/convoy/follower_2".to_string()));
        let mut checked = check(&ks).expect("valid");
        checked.sort();
        let mut made_sorted = made.clone();
        made_sorted.sort();
        assert_eq!(checked, made_sorted);
        assert!(matches!(create(&ks, &plan), Err(Error::Exists { .. })));

        // Permissions altered after signing.
        let f2 = enclave_dir(&ks, "/convoy/follower_2");
        let p7s = std::fs::read_to_string(f2.join("permissions.p7s")).expect("read");
        std::fs::write(f2.join("permissions.p7s"), p7s.replace("rt/robot2/cmd_vel<", "rt/robot1/cmd_vel<")).expect("w");
        let e = check_enclave(&f2).expect_err("altered").to_string();
        assert!(e.contains("follower_2/permissions.p7s") && e.contains("signature"), "{e}");

        // An expired certificate.
        let ca = pki::Ca::load(&ks).expect("ca");
        let f1 = enclave_dir(&ks, "/convoy/follower_1");
        let past = pki::Period { not_before_unix: 1_600_000_000, not_after_unix: 1_700_000_000 };
        reissue(&ca, &f1, "/convoy/follower_1", past);
        let e = check_enclave(&f1).expect_err("expired").to_string();
        assert!(e.contains("follower_1/cert.pem") && e.contains("expired"), "{e}");

        // A certificate from another CA.
        let other = pki::new_ca("someone else", pki::Period::from_now_days(30)).expect("ca");
        let (cert, key) = pki::issue(&other, "/convoy/leader", pki::Period::from_now_days(30), 7).expect("issued");
        let leader = enclave_dir(&ks, "/convoy/leader");
        std::fs::write(leader.join("cert.pem"), cert.to_pem().expect("pem")).expect("w");
        std::fs::write(leader.join("key.pem"), key.private_key_to_pem_pkcs8().expect("pem")).expect("w");
        let e = check_enclave(&leader).expect_err("other CA").to_string();
        assert!(e.contains("leader/cert.pem") && e.contains("identity CA"), "{e}");

        // A key that is not the certificate's.
        let plant = enclave_dir(&ks, "/convoy/plant");
        std::fs::write(plant.join("key.pem"), key.private_key_to_pem_pkcs8().expect("pem")).expect("w");
        let e = check_enclave(&plant).expect_err("wrong key").to_string();
        assert!(e.contains("plant/key.pem"), "{e}");
        assert!(check(&ks).is_err());
    }

    #[test]
    fn grants_and_signatures_are_checked_as_strictly_as_rustdds_checks_them() {
        let d = tempfile::tempdir().expect("tmp");
        let ks = d.path().join("ks");
        let plan = Plan {
            robots: 4,
            domain_id: 5,
            valid_days: 30,
            rtps_sign: false,
            hear_convoy_leader: Vec::new(),
            bags: Default::default(),
        };
        create(&ks, &plan).expect("created");
        let ca = pki::Ca::load(&ks).expect("ca");
        let enclave = enclave_dir(&ks, "/convoy/follower_2");
        let xml = std::fs::read_to_string(enclave.join("permissions.xml")).expect("read");
        let field = |tag: &str| {
            let at = xml.find(&format!("<{tag}>")).expect("tag") + tag.len() + 2;
            xml[at..].split('<').next().expect("text").to_string()
        };
        let (from, until) = (field("not_before"), field("not_after"));
        // Each case: the permissions as signed, and what the refusal must say.
        let resign = |text: &str, signer: &pki::Ca| {
            std::fs::write(enclave.join("permissions.p7s"), pki::sign(signer, text).expect("signed")).expect("w");
            check_enclave(&enclave).map(|_| ()).map_err(|e| e.to_string())
        };
        let subject = "<subject_name>CN=/convoy/follower_2</subject_name>";
        let cases: Vec<(String, &str)> = vec![
            // Another subject's grant only, and one that names more than the subject.
            (
                xml.replace(subject, "<subject_name>CN=/convoy/follower_3</subject_name>"),
                "grants nothing to CN=/convoy/follower_2",
            ),
            (xml.replace(subject, "<subject_name>CN=/convoy/follower_2,O=x</subject_name>"), "grants nothing"),
            // Not valid yet, and no longer valid.
            (xml.replace(&from, "2099-01-01T00:00:00"), "is valid from 2099-01-01T00:00:00"),
            (xml.replace(&until, "2021-01-01T00:00:00"), "to 2021-01-01T00:00:00, not now"),
        ];
        for (text, says) in &cases {
            let e = resign(text, &ca).expect_err(says);
            assert!(e.contains("follower_2/permissions.p7s") && e.contains(says), "{e}");
        }
        // The subject's own grant decides, not the first validity of the file:
        // another subject's grant, valid, comes first; the subject's has expired.
        let other = xml.replace(subject, "<subject_name>CN=/convoy/follower_3</subject_name>");
        let grant = |t: &str| t[t.find("<grant ").expect("grant")..t.find("</grant>").expect("end") + 8].to_string();
        let two = xml.replace(&grant(&xml), &(grant(&other) + &grant(&xml).replace(&until, "2021-01-01T00:00:00")));
        let e = resign(&two, &ca).expect_err("expired own grant");
        assert!(e.contains("not now"), "{e}");
        // Signed by an identity that chains to the CA (follower 3's), granting
        // follower 2 what follower 3 may: refused, where a chain check passed it.
        let f3 = enclave_dir(&ks, "/convoy/follower_3");
        let identity = pki::Ca {
            cert: pki::read_cert(&f3.join("cert.pem")).expect("cert"),
            key: pki::read_key(&f3.join("key.pem")).expect("key"),
        };
        let e = resign(&xml.replace("robot2/cmd_vel", "robot1/cmd_vel"), &identity).expect_err("identity signed");
        assert!(e.contains("permissions.p7s") && e.contains("permissions CA's key"), "{e}");
        // The CA's own signature of the same document passes.
        resign(&xml, &ca).expect("the CA's signature");

        // Altered governance.
        let g = std::fs::read_to_string(enclave.join("governance.p7s")).expect("read");
        std::fs::write(
            enclave.join("governance.p7s"),
            g.replace("<enable_join_access_control>true", "<enable_join_access_control>false"),
        )
        .expect("w");
        let e = check_enclave(&enclave).expect_err("altered governance").to_string();
        assert!(e.contains("follower_2/governance.p7s") && e.contains("signature"), "{e}");

        // A certificate not valid yet.
        let f1 = enclave_dir(&ks, "/convoy/follower_1");
        let soon = pki::Period { not_before_unix: 4_000_000_000, not_after_unix: 4_100_000_000 };
        reissue(&ca, &f1, "/convoy/follower_1", soon);
        let e = check_enclave(&f1).expect_err("not yet valid").to_string();
        assert!(e.contains("follower_1/cert.pem") && e.contains("not valid before"), "{e}");
    }
}
