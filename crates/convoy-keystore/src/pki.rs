//! Keys, certificates and signed documents, by OpenSSL: no certificate
//! code of our own beyond the calls.

use crate::{Error, Result};
use openssl::asn1::{Asn1Integer, Asn1Time};
use openssl::bn::BigNum;
use openssl::ec::{EcGroup, EcKey};
use openssl::hash::MessageDigest;
use openssl::nid::Nid;
use openssl::pkcs7::{Pkcs7, Pkcs7Flags};
use openssl::pkey::{PKey, Private};
use openssl::stack::Stack;
use openssl::x509::extension::{BasicConstraints, KeyUsage};
use openssl::x509::store::X509StoreBuilder;
use openssl::x509::{X509Builder, X509NameBuilder, X509StoreContext, X509};
use std::path::Path;

/// A certificate authority: its certificate and private key.
#[derive(Debug, Clone)]
pub struct Ca {
    /// Self-signed.
    pub cert: X509,
    /// Its key.
    pub key: PKey<Private>,
}

impl Ca {
    /// The CA of the keystore `dir` (`public/ca.cert.pem`, `private/ca.key.pem`), to issue more identities.
    pub fn load(dir: &Path) -> Result<Self> {
        Ok(Self { cert: read_cert(&dir.join("public/ca.cert.pem"))?, key: read_key(&dir.join("private/ca.key.pem"))? })
    }
}

fn ssl(what: &str) -> impl Fn(openssl::error::ErrorStack) -> Error + '_ {
    move |e| Error::Ssl { what: what.to_string(), reason: e.to_string() }
}

/// A new EC P-256 key (what SROS2 makes).
pub fn new_key() -> Result<PKey<Private>> {
    let group = EcGroup::from_curve_name(Nid::X9_62_PRIME256V1).map_err(ssl("the P-256 curve"))?;
    let ec = EcKey::generate(&group).map_err(ssl("an EC key"))?;
    PKey::from_ec_key(ec).map_err(ssl("an EC key"))
}

/// When a certificate is valid, Unix seconds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Period {
    /// Not before.
    pub not_before_unix: i64,
    /// Not after.
    pub not_after_unix: i64,
}

impl Period {
    /// From now (less a minute, for clocks a little behind) for `days` days.
    pub fn from_now_days(days: u32) -> Self {
        let now = std::time::SystemTime::UNIX_EPOCH.elapsed().map_or(0, |d| d.as_secs() as i64);
        Self { not_before_unix: now - 60, not_after_unix: now + i64::from(days) * 86_400 }
    }
}

fn certificate(
    subject_cn: &str,
    issuer: Option<&Ca>,
    key: &PKey<Private>,
    period: Period,
    serial: u32,
) -> Result<X509> {
    let what = format!("the certificate of {subject_cn}");
    let e = ssl(&what);
    let mut name = X509NameBuilder::new().map_err(&e)?;
    name.append_entry_by_nid(Nid::COMMONNAME, subject_cn).map_err(&e)?;
    let name = name.build();
    let mut b = X509Builder::new().map_err(&e)?;
    b.set_version(2).map_err(&e)?;
    let serial: BigNum = BigNum::from_u32(serial).map_err(&e)?;
    let serial = Asn1Integer::from_bn(&serial).map_err(&e)?;
    b.set_serial_number(&serial).map_err(&e)?;
    b.set_subject_name(&name).map_err(&e)?;
    b.set_issuer_name(issuer.map_or(&name, |ca| ca.cert.subject_name())).map_err(&e)?;
    b.set_pubkey(key).map_err(&e)?;
    let (not_before, not_after): (Asn1Time, Asn1Time) = (
        Asn1Time::from_unix(period.not_before_unix).map_err(&e)?,
        Asn1Time::from_unix(period.not_after_unix).map_err(&e)?,
    );
    b.set_not_before(&not_before).map_err(&e)?;
    b.set_not_after(&not_after).map_err(&e)?;
    match issuer {
        None => {
            b.append_extension(BasicConstraints::new().critical().ca().build().map_err(&e)?).map_err(&e)?;
            b.append_extension(
                KeyUsage::new().critical().key_cert_sign().crl_sign().digital_signature().build().map_err(&e)?,
            )
            .map_err(&e)?;
        }
        Some(_) => {
            b.append_extension(BasicConstraints::new().critical().build().map_err(&e)?).map_err(&e)?;
            b.append_extension(KeyUsage::new().critical().digital_signature().key_agreement().build().map_err(&e)?)
                .map_err(&e)?;
        }
    }
    b.sign(issuer.map_or(key, |ca| &ca.key), MessageDigest::sha256()).map_err(&e)?;
    Ok(b.build())
}

/// A new self-signed CA named `cn`.
pub fn new_ca(cn: &str, period: Period) -> Result<Ca> {
    let key = new_key()?;
    Ok(Ca { cert: certificate(cn, None, &key, period, 1)?, key })
}

/// A new identity for `subject_cn` (an enclave), issued by `ca`: its certificate and key.
pub fn issue(ca: &Ca, subject_cn: &str, period: Period, serial: u32) -> Result<(X509, PKey<Private>)> {
    let key = new_key()?;
    Ok((certificate(subject_cn, Some(ca), &key, period, serial)?, key))
}

/// `document` signed by `ca` as S/MIME (clear-signed, detached, text), as SROS2 signs governance and permissions.
pub fn sign(ca: &Ca, document: &str) -> Result<Vec<u8>> {
    let e = ssl("an S/MIME signature");
    let flags = Pkcs7Flags::DETACHED | Pkcs7Flags::TEXT;
    let certs = Stack::new().map_err(&e)?;
    let p7 = Pkcs7::sign(&ca.cert, &ca.key, &certs, document.as_bytes(), flags).map_err(&e)?;
    p7.to_smime(document.as_bytes(), flags).map_err(&e)
}

/// The document of the S/MIME `signed`, if `ca`'s own key signed it and it
/// was not altered since. A certificate that merely chains to `ca` (any
/// enclave's identity, where one CA issues both) does not do: the signer is
/// looked up among `ca` alone, never among the certificates the message
/// carries, as DDS Security checks against the permissions CA's key.
pub fn verify_signed(ca: &X509, signed: &[u8], file: &Path) -> Result<String> {
    let bad = |reason: String| Error::Invalid { file: file.to_path_buf(), reason };
    let (p7, content) = Pkcs7::from_smime(signed).map_err(|e| bad(format!("not S/MIME ({e})")))?;
    let mut store = X509StoreBuilder::new().map_err(ssl("a certificate store"))?;
    store.add_cert(ca.clone()).map_err(ssl("a certificate store"))?;
    let store = store.build();
    let mut certs = Stack::new().map_err(ssl("a certificate stack"))?;
    certs.push(ca.clone()).map_err(ssl("a certificate stack"))?;
    let mut out = Vec::new();
    p7.verify(&certs, &store, content.as_deref(), Some(&mut out), Pkcs7Flags::TEXT | Pkcs7Flags::NOINTERN)
        .map_err(|e| bad(format!("its signature does not verify with the permissions CA's key ({e})")))?;
    String::from_utf8(out).map_err(|_| bad("the signed document is not UTF-8".into()))
}

/// Whether `cert` was issued by `ca` and is valid now; the reason if not.
pub fn verify_certificate(ca: &X509, cert: &X509, file: &Path) -> Result<()> {
    let bad = |reason: String| Error::Invalid { file: file.to_path_buf(), reason };
    let now = Asn1Time::days_from_now(0).map_err(ssl("the time"))?;
    if cert.not_after() < now {
        return Err(bad(format!("the certificate expired on {}", cert.not_after())));
    }
    if cert.not_before() > now {
        return Err(bad(format!("the certificate is not valid before {}", cert.not_before())));
    }
    let mut store = X509StoreBuilder::new().map_err(ssl("a certificate store"))?;
    store.add_cert(ca.clone()).map_err(ssl("a certificate store"))?;
    let store = store.build();
    let chain = Stack::new().map_err(ssl("a certificate stack"))?;
    let mut ctx = X509StoreContext::new().map_err(ssl("a certificate check"))?;
    let ok = ctx
        .init(&store, cert, &chain, |c| Ok(c.verify_cert()?.then_some(()).ok_or_else(|| c.error())))
        .map_err(ssl("a certificate check"))?;
    ok.map_err(|e| bad(format!("not issued by the identity CA ({e})")))
}

/// The common name of `cert`'s subject.
pub fn common_name(cert: &X509) -> Option<String> {
    cert.subject_name().entries_by_nid(Nid::COMMONNAME).next()?.data().to_string().ok()
}

/// A PEM certificate from `file`.
pub fn read_cert(file: &Path) -> Result<X509> {
    let pem = crate::read(file)?;
    X509::from_pem(&pem)
        .map_err(|e| Error::Invalid { file: file.to_path_buf(), reason: format!("not a PEM certificate ({e})") })
}

/// A PEM private key from `file`.
pub fn read_key(file: &Path) -> Result<PKey<Private>> {
    let pem = crate::read(file)?;
    PKey::private_key_from_pem(&pem)
        .map_err(|e| Error::Invalid { file: file.to_path_buf(), reason: format!("not a PEM private key ({e})") })
}
