//! A permissions document read back as DDS Security reads it: each grant's
//! subject as a distinguished name, compared with a certificate's subject
//! attribute by attribute, and the validity of that subject's own grant.
//!
//! DDS Security 1.1 (9.4.1.3) writes a grant's `subject_name` as an X.509
//! subject in the string form of RFC 4514. That form lists the relative
//! distinguished names from the last to the first, so a name is read back
//! into the certificate's order before the two are compared.

use std::fmt;

/// A distinguished name: its relative distinguished names in the
/// certificate's order, each a set of (attribute type, value) pairs, the type
/// in upper case (RFC 4514's descriptors compare without case), sorted.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Dn(Vec<Vec<(String, String)>>);

impl Dn {
    /// A certificate's subject: each entry is one relative distinguished name
    /// (OpenSSL gives multi-valued ones as entries with the same set number;
    /// SROS2 and convoy make none).
    pub fn of_certificate(name: &openssl::x509::X509NameRef) -> Option<Self> {
        let rdns = name
            .entries()
            .map(|e| {
                let nid = e.object().nid();
                let kind = nid.short_name().map(str::to_string).unwrap_or_else(|_| e.object().to_string());
                let value = e.data().to_string().ok()?;
                Some(vec![(kind.to_ascii_uppercase(), value)])
            })
            .collect::<Option<Vec<_>>>()?;
        Some(Self(rdns))
    }

    /// Parses RFC 4514's string form: `CN=/convoy/plant`, `CN=a\,b,O=x`,
    /// `CN=x+UID=7`, with `\` escaping a special character or two hex digits.
    pub fn parse(text: &str) -> Result<Self, String> {
        let mut rdns = Vec::new();
        let mut rdn = Vec::new();
        // `kept`: how much of the value ends in an escape, which trimming leaves.
        let (mut kind, mut value, mut in_value, mut kept) = (String::new(), Vec::<u8>::new(), false, 0);
        let mut chars = text.trim_start().chars().peekable();
        let finish = |kind: &mut String, value: &mut Vec<u8>, rdn: &mut Vec<(String, String)>| -> Result<(), String> {
            let k = kind.trim().to_ascii_uppercase();
            let v = String::from_utf8(std::mem::take(value)).map_err(|_| "a value that is not UTF-8".to_string())?;
            if k.is_empty() || !k.chars().all(|c| c.is_ascii_alphanumeric() || c == '.' || c == '-') {
                return Err(format!("`{}` is not an attribute type", kind.trim()));
            }
            rdn.push((k, v));
            kind.clear();
            Ok(())
        };
        while let Some(c) = chars.next() {
            match (in_value, c) {
                (false, '=') => {
                    in_value = true;
                    kept = 0;
                    // Spaces after the `=` are not the value's (RFC 2253 readers allow them).
                    while chars.peek() == Some(&' ') {
                        chars.next();
                    }
                }
                (false, ',' | '+') => return Err(format!("`{}` has no `=`", kind.trim())),
                (false, c) => kind.push(c),
                (true, '\\') => {
                    let Some(next) = chars.next() else { return Err("a `\\` at the end".into()) };
                    if next.is_ascii_hexdigit() {
                        let low = chars.next().filter(char::is_ascii_hexdigit).ok_or("`\\` and one hex digit")?;
                        let byte = u8::from_str_radix(&format!("{next}{low}"), 16).map_err(|e| e.to_string())?;
                        value.push(byte);
                    } else {
                        value.extend(next.to_string().as_bytes());
                    }
                    kept = value.len();
                }
                (true, ',' | '+') => {
                    trim_end(&mut value, kept);
                    finish(&mut kind, &mut value, &mut rdn)?;
                    in_value = false;
                    if c == ',' {
                        rdn.sort();
                        rdns.push(std::mem::take(&mut rdn));
                    }
                }
                (true, c) => value.extend(c.to_string().as_bytes()),
            }
        }
        if !in_value {
            return Err(if kind.trim().is_empty() { "an empty name".into() } else { format!("`{kind}` has no `=`") });
        }
        trim_end(&mut value, kept);
        finish(&mut kind, &mut value, &mut rdn)?;
        rdn.sort();
        rdns.push(rdn);
        // RFC 4514 writes the last relative distinguished name first.
        rdns.reverse();
        Ok(Self(rdns))
    }
}

/// Drops a value's trailing spaces, down to its first `kept` bytes (which end
/// in an escape).
fn trim_end(value: &mut Vec<u8>, kept: usize) {
    while value.len() > kept && value.last() == Some(&b' ') {
        value.pop();
    }
}

impl fmt::Display for Dn {
    /// RFC 4514's form, the last relative distinguished name first.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let rdns: Vec<String> = self
            .0
            .iter()
            .rev()
            .map(|rdn| rdn.iter().map(|(k, v)| format!("{k}={}", escape(v))).collect::<Vec<_>>().join("+"))
            .collect();
        f.write_str(&rdns.join(","))
    }
}

fn escape(v: &str) -> String {
    let mut out = String::new();
    for (i, c) in v.chars().enumerate() {
        let edge = (i == 0 && (c == ' ' || c == '#')) || (i + 1 == v.chars().count() && c == ' ');
        if edge || matches!(c, ',' | '+' | '"' | '\\' | '<' | '>' | ';' | '=') {
            out.push('\\');
        }
        out.push(c);
    }
    out
}

/// One `<grant>` of a permissions document.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct GrantEntry {
    /// The `name` attribute.
    pub name: String,
    /// Its `subject_name`.
    pub subject: Dn,
    /// `validity/not_before`, `YYYY-MM-DDThh:mm:ss` (UTC).
    pub not_before: String,
    /// `validity/not_after`, likewise.
    pub not_after: String,
}

/// Every grant of the permissions document `xml`, or what is wrong with it.
pub fn grants(xml: &str) -> Result<Vec<GrantEntry>, String> {
    let doc = roxmltree::Document::parse(xml).map_err(|e| format!("not XML ({e})"))?;
    let mut out = Vec::new();
    for grant in doc.descendants().filter(|n| n.has_tag_name("grant")) {
        let name = grant.attribute("name").unwrap_or("").to_string();
        let text = |path: &[&str]| -> Result<String, String> {
            let mut node = grant;
            for tag in path {
                node = node
                    .children()
                    .find(|c| c.has_tag_name(*tag))
                    .ok_or_else(|| format!("grant `{name}` has no {}", path.join("/")))?;
            }
            Ok(node.text().unwrap_or("").trim().to_string())
        };
        let subject_text = text(&["subject_name"])?;
        let subject =
            Dn::parse(&subject_text).map_err(|e| format!("grant `{name}`: subject_name `{subject_text}`: {e}"))?;
        let time = |path: &[&str]| -> Result<String, String> {
            let t = text(path)?;
            date_time(&t).ok_or_else(|| {
                format!("grant `{name}`: {} `{t}` is not a date and time (YYYY-MM-DDThh:mm:ss)", path.join("/"))
            })
        };
        let not_before = time(&["validity", "not_before"])?;
        let not_after = time(&["validity", "not_after"])?;
        out.push(GrantEntry { name, subject, not_before, not_after });
    }
    Ok(out)
}

/// `YYYY-MM-DDThh:mm:ss`, with an optional `Z` (the only zone DDS Security's
/// documents use), as it compares as text; `None` if it is not that.
fn date_time(t: &str) -> Option<String> {
    let core = t.strip_suffix('Z').unwrap_or(t);
    let b = core.as_bytes();
    let shape = b.len() == 19
        && b.iter().enumerate().all(|(i, &c)| match i {
            4 | 7 => c == b'-',
            10 => c == b'T',
            13 | 16 => c == b':',
            _ => c.is_ascii_digit(),
        });
    shape.then(|| core.to_string())
}

/// What the grants give `subject` at `now` (`YYYY-MM-DDThh:mm:ss`): the
/// subject's own grant that is valid now, or why there is none.
pub fn grant_for<'a>(grants: &'a [GrantEntry], subject: &Dn, now: &str) -> Result<&'a GrantEntry, String> {
    let own: Vec<&GrantEntry> = grants.iter().filter(|g| &g.subject == subject).collect();
    if let Some(g) = own.iter().find(|g| g.not_before.as_str() <= now && now <= g.not_after.as_str()) {
        return Ok(g);
    }
    match own.first() {
        None => Err(format!("grants nothing to {subject}, the subject of cert.pem")),
        Some(g) => Err(format!(
            "the grant to {subject} is valid from {} to {}, not now ({now} UTC)",
            g.not_before, g.not_after
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dn(pairs: &[&[(&str, &str)]]) -> Dn {
        Dn(pairs.iter().map(|r| r.iter().map(|(k, v)| (k.to_string(), v.to_string())).collect()).collect())
    }

    #[test]
    fn names_parse_as_rfc_4514_writes_them() {
        assert_eq!(Dn::parse("CN=/convoy/plant").unwrap(), dn(&[&[("CN", "/convoy/plant")]]));
        // The last relative distinguished name first; types without case; spaces around.
        assert_eq!(Dn::parse(" cn = x , O=Acme ").unwrap(), dn(&[&[("O", "Acme")], &[("CN", "x")]]));
        // Escapes, of a special character and of hex digits; an escaped trailing space stays.
        assert_eq!(Dn::parse(r"CN=a\,b\2Bc\ ").unwrap(), dn(&[&[("CN", "a,b+c ")]]));
        // A multi-valued one is a set.
        assert_eq!(Dn::parse("UID=7+CN=x").unwrap(), Dn::parse("CN=x+UID=7").unwrap());
        for bad in ["", "CN", "CN=x,", "=x", "C N=x", r"CN=x\", r"CN=\4"] {
            assert!(Dn::parse(bad).is_err(), "{bad:?} parsed");
        }
        let d = Dn::parse(r"CN=a\,b,O=x").unwrap();
        assert_eq!(d.to_string(), r"CN=a\,b,O=x");
        assert_eq!(Dn::parse(&d.to_string()).unwrap(), d);
    }

    #[test]
    fn a_subject_matches_its_own_grant_whole_and_takes_that_grants_validity() {
        let xml = r#"<dds><permissions>
          <grant name="other"><subject_name>CN=/convoy/plant,O=elsewhere</subject_name>
            <validity><not_before>2020-01-01T00:00:00</not_before><not_after>2099-01-01T00:00:00</not_after></validity>
          </grant>
          <grant name="plant"><subject_name>CN=/convoy/plant</subject_name>
            <validity><not_before>2020-01-01T00:00:00</not_before><not_after>2021-01-01T00:00:00Z</not_after></validity>
          </grant>
        </permissions></dds>"#;
        let all = grants(xml).unwrap();
        assert_eq!(all.len(), 2);
        let plant = Dn::parse("CN=/convoy/plant").unwrap();
        // The other grant names more than the subject, and is valid now: it is not the plant's.
        let e = grant_for(&all, &plant, "2026-12-24T00:00:00").unwrap_err();
        assert!(e.contains("valid from 2020-01-01T00:00:00 to 2021-01-01T00:00:00, not now"), "{e}");
        assert_eq!(grant_for(&all, &plant, "2020-06-01T00:00:00").unwrap().name, "plant");
        let e = grant_for(&all, &Dn::parse("CN=/convoy/plan").unwrap(), "2020-06-01T00:00:00").unwrap_err();
        assert!(e.contains("grants nothing to CN=/convoy/plan"), "{e}");
        let bad = xml.replace("2021-01-01T00:00:00Z", "next year");
        assert!(grants(&bad).unwrap_err().contains("validity/not_after `next year` is not a date"));
        assert!(grants(&xml.replace("<subject_name>CN=/convoy/plant</subject_name>", "")).is_err());
    }
}
