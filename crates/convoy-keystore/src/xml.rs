//! The governance and permissions documents of DDS Security 1.1, in the
//! form SROS2 writes them.

use crate::policy::Grant;

fn escape(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;")
}

/// The domain governance for `domain_id`: participants must authenticate
/// (none unauthenticated is admitted), joining is access-controlled,
/// discovery and liveliness are encrypted, every topic's reads and writes
/// are access-controlled, and every topic's submessages (`metadata`) are
/// encrypted and authenticated (AES-GCM), payload included; RTPS messages
/// are signed as a whole when `rtps_sign`.
///
/// The payload is not encrypted a second time on its own
/// (`data_protection_kind` NONE, where SROS2's default says ENCRYPT): that
/// only matters where a payload outlives its submessage (a persistence
/// service), and it costs a second AES-GCM pass on every message.
pub fn governance(domain_id: u16, rtps_sign: bool) -> String {
    let rtps = if rtps_sign { "SIGN" } else { "NONE" };
    format!(
        r#"<?xml version="1.0" encoding="UTF-8"?>
<dds xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://www.omg.org/spec/DDS-Security/20170801/omg_shared_ca_governance.xsd">
  <domain_access_rules>
    <domain_rule>
      <domains>
        <id>{domain_id}</id>
      </domains>
      <allow_unauthenticated_participants>false</allow_unauthenticated_participants>
      <enable_join_access_control>true</enable_join_access_control>
      <discovery_protection_kind>ENCRYPT</discovery_protection_kind>
      <liveliness_protection_kind>ENCRYPT</liveliness_protection_kind>
      <rtps_protection_kind>{rtps}</rtps_protection_kind>
      <topic_access_rules>
        <topic_rule>
          <topic_expression>*</topic_expression>
          <enable_discovery_protection>true</enable_discovery_protection>
          <enable_liveliness_protection>true</enable_liveliness_protection>
          <enable_read_access_control>true</enable_read_access_control>
          <enable_write_access_control>true</enable_write_access_control>
          <metadata_protection_kind>ENCRYPT</metadata_protection_kind>
          <data_protection_kind>NONE</data_protection_kind>
        </topic_rule>
      </topic_access_rules>
    </domain_rule>
  </domain_access_rules>
</dds>
"#
    )
}

/// The validity of a grant, `YYYY-MM-DDThh:mm:ss` (UTC).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Validity {
    /// Not before.
    pub not_before: String,
    /// Not after.
    pub not_after: String,
}

fn topics(tag: &str, topics: &[String]) -> String {
    if topics.is_empty() {
        return String::new();
    }
    let items: String = topics.iter().map(|t| format!("            <topic>{}</topic>\n", escape(t))).collect();
    format!("        <{tag}>\n          <topics>\n{items}          </topics>\n        </{tag}>\n")
}

/// The permissions of one enclave on `domain_id`: what `grant` allows, and
/// nothing else (default DENY).
pub fn permissions(grant: &Grant, domain_id: u16, validity: &Validity) -> String {
    let enclave = escape(&grant.enclave);
    format!(
        r#"<?xml version="1.0" encoding="UTF-8"?>
<dds xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://www.omg.org/spec/DDS-Security/20170801/omg_shared_ca_permissions.xsd">
  <permissions>
    <grant name="{enclave}">
      <subject_name>CN={enclave}</subject_name>
      <validity>
        <not_before>{}</not_before>
        <not_after>{}</not_after>
      </validity>
      <allow_rule>
        <domains>
          <id>{domain_id}</id>
        </domains>
{}{}      </allow_rule>
      <default>DENY</default>
    </grant>
  </permissions>
</dds>
"#,
        validity.not_before,
        validity.not_after,
        topics("publish", &grant.publish),
        topics("subscribe", &grant.subscribe),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_grant_lists_its_topics_and_denies_the_rest() {
        let g =
            Grant { enclave: "/convoy/leader".into(), publish: vec!["rt/robot0/cmd_vel".into()], subscribe: vec![] };
        let v = Validity { not_before: "2026-01-01T00:00:00".into(), not_after: "2036-01-01T00:00:00".into() };
        let x = permissions(&g, 7, &v);
        assert!(x.contains("<subject_name>CN=/convoy/leader</subject_name>"));
        assert!(x.contains("<id>7</id>") && x.contains("<topic>rt/robot0/cmd_vel</topic>"));
        assert!(x.contains("<publish>") && !x.contains("<subscribe>"));
        assert!(x.contains("<default>DENY</default>"));
        let gov = governance(7, true);
        assert!(gov.contains("<allow_unauthenticated_participants>false"));
        assert!(gov.contains("<metadata_protection_kind>ENCRYPT") && gov.contains("<rtps_protection_kind>SIGN"));
        assert!(governance(7, false).contains("<rtps_protection_kind>NONE"));
    }
}
