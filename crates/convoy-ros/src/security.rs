//! The ROS 2 security environment, read as rcl reads it, and what it means
//! for one node's DDS participant.
//!
//! | variable | meaning |
//! | --- | --- |
//! | `ROS_SECURITY_ENABLE` | `true`: use DDS Security; `false` or unset: do not |
//! | `ROS_SECURITY_STRATEGY` | `Enforce`: refuse to start without valid credentials; `Permissive` (default): run unsecured, with a warning, when the enclave's files are missing |
//! | `ROS_SECURITY_KEYSTORE` | the keystore directory (`convoy keystore create` makes one) |
//! | `ROS_SECURITY_ENCLAVE_OVERRIDE` | the enclave every node of this process uses, instead of its own |
//!
//! A node's enclave is `/convoy/<node name>` (`/convoy/plant`,
//! `/convoy/follower_3`), its files in `<keystore>/enclaves/convoy/<node
//! name>/`. rcl treats any `ROS_SECURITY_ENABLE` other than `true` as
//! disabled and any strategy other than `Enforce` as permissive; convoy
//! refuses values that are neither, so that a typo (`True`, `enforce`)
//! never silently runs a robot unsecured.

use crate::{Result, RosError};
use std::path::PathBuf;

pub use convoy_names::{enclave_dir, enclave_of, ENCLAVE_FILES};

/// What a node does when its credentials are missing.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Strategy {
    /// Refuse to start.
    Enforce,
    /// Run unsecured, and say so.
    Permissive,
}

/// The security variables of a process.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SecurityEnv {
    /// `ROS_SECURITY_ENABLE=true`.
    pub enabled: bool,
    /// `ROS_SECURITY_STRATEGY`.
    pub strategy: Strategy,
    /// `ROS_SECURITY_KEYSTORE`.
    pub keystore: Option<PathBuf>,
    /// `ROS_SECURITY_ENCLAVE_OVERRIDE`.
    pub enclave_override: Option<String>,
}

/// How one node's participant is built.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Secured {
    /// Security is not enabled.
    Off,
    /// Enabled, Permissive, and the credentials are missing: unsecured, with this warning.
    Unsecured(String),
    /// With the enclave `name`, whose files are in `dir`.
    Enclave {
        /// The enclave, `/convoy/plant`.
        name: String,
        /// Its directory in the keystore.
        dir: PathBuf,
    },
}

impl SecurityEnv {
    /// Security off.
    pub const OFF: SecurityEnv =
        SecurityEnv { enabled: false, strategy: Strategy::Permissive, keystore: None, enclave_override: None };

    /// Reads the variables through `lookup`.
    pub fn from_lookup(lookup: impl Fn(&str) -> Option<String>) -> Result<Self> {
        let get = |k: &str| lookup(k).map(|v| v.trim().to_string()).filter(|v| !v.is_empty());
        let enabled = match get("ROS_SECURITY_ENABLE").as_deref() {
            None | Some("false") => false,
            Some("true") => true,
            Some(v) => {
                return Err(RosError::Env {
                    var: "ROS_SECURITY_ENABLE",
                    value: v.into(),
                    allowed: "true or false (as rcl spells them)".into(),
                })
            }
        };
        let strategy = match get("ROS_SECURITY_STRATEGY").as_deref() {
            None | Some("Permissive") => Strategy::Permissive,
            Some("Enforce") => Strategy::Enforce,
            Some(v) => {
                return Err(RosError::Env {
                    var: "ROS_SECURITY_STRATEGY",
                    value: v.into(),
                    allowed: "Enforce or Permissive (as rcl spells them)".into(),
                })
            }
        };
        let enclave_override = match get("ROS_SECURITY_ENCLAVE_OVERRIDE") {
            Some(e) if !e.starts_with('/') || e.contains("..") => {
                return Err(RosError::Env {
                    var: "ROS_SECURITY_ENCLAVE_OVERRIDE",
                    value: e,
                    allowed: "an absolute enclave path such as /convoy/plant, without ..".into(),
                })
            }
            e => e,
        };
        Ok(Self { enabled, strategy, keystore: get("ROS_SECURITY_KEYSTORE").map(PathBuf::from), enclave_override })
    }

    /// The variables that give a child process this environment, as
    /// [`SecurityEnv::from_lookup`] reads them (unset ones are `None`:
    /// remove them from the child's environment).
    pub fn vars(&self) -> [(&'static str, Option<String>); 4] {
        let strategy = match self.strategy {
            Strategy::Enforce => "Enforce",
            Strategy::Permissive => "Permissive",
        };
        [
            ("ROS_SECURITY_ENABLE", Some(if self.enabled { "true" } else { "false" }.to_string())),
            ("ROS_SECURITY_STRATEGY", Some(strategy.to_string())),
            ("ROS_SECURITY_KEYSTORE", self.keystore.as_ref().map(|k| k.display().to_string())),
            ("ROS_SECURITY_ENCLAVE_OVERRIDE", self.enclave_override.clone()),
        ]
    }

    /// How the node `node_name` builds its participant: unsecured, or with
    /// which enclave. Under Enforce a missing keystore or file is an error
    /// that names it; under Permissive it is a warning, and the node runs
    /// unsecured. Files that exist are checked when the participant is
    /// built.
    pub fn decide(&self, node_name: &str) -> Result<Secured> {
        if !self.enabled {
            return Ok(Secured::Off);
        }
        let name = self.enclave_override.clone().unwrap_or_else(|| enclave_of(node_name));
        let why = match &self.keystore {
            None => "ROS_SECURITY_KEYSTORE is not set".to_string(),
            Some(keystore) => {
                let dir = enclave_dir(keystore, &name);
                match ENCLAVE_FILES.iter().map(|f| dir.join(f)).find(|p| !p.is_file()) {
                    Some(p) => format!("{} is missing (enclave {name})", p.display()),
                    None => return Ok(Secured::Enclave { name, dir }),
                }
            }
        };
        match self.strategy {
            Strategy::Enforce => Err(RosError::Security(format!(
                "ROS_SECURITY_STRATEGY=Enforce and {why}: refusing to start {node_name} without credentials"
            ))),
            Strategy::Permissive => Ok(Secured::Unsecured(format!(
                "ROS_SECURITY_ENABLE=true but {why}; ROS_SECURITY_STRATEGY=Permissive, so {node_name} runs UNSECURED: \
                 any participant on the domain can read its topics and write to them"
            ))),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn env(vars: &[(&str, &str)]) -> Result<SecurityEnv> {
        let vars: Vec<(String, String)> = vars.iter().map(|(k, v)| (k.to_string(), v.to_string())).collect();
        SecurityEnv::from_lookup(|k| vars.iter().find(|(n, _)| n == k).map(|(_, v)| v.clone()))
    }

    fn keystore_with(enclave: &str, files: &[&str]) -> tempfile::TempDir {
        let d = tempfile::tempdir().expect("tmp");
        let dir = enclave_dir(d.path(), enclave);
        std::fs::create_dir_all(&dir).expect("mkdir");
        for f in files {
            std::fs::write(dir.join(f), "x").expect("write");
        }
        d
    }

    #[test]
    fn unset_or_false_is_off_and_values_rcl_would_misread_are_refused() {
        assert_eq!(env(&[]).expect("ok"), SecurityEnv::OFF);
        assert_eq!(env(&[("ROS_SECURITY_ENABLE", "false")]).expect("ok").decide("plant").expect("ok"), Secured::Off);
        for (var, value) in [
            ("ROS_SECURITY_ENABLE", "True"),
            ("ROS_SECURITY_ENABLE", "1"),
            ("ROS_SECURITY_STRATEGY", "enforce"),
            ("ROS_SECURITY_ENCLAVE_OVERRIDE", "convoy/plant"),
            ("ROS_SECURITY_ENCLAVE_OVERRIDE", "/convoy/../x"),
        ] {
            let e = env(&[(var, value)]).expect_err(value).to_string();
            assert!(e.contains(var) && e.contains(value), "{e}");
        }
    }

    #[test]
    fn vars_give_back_the_same_environment() {
        let e = SecurityEnv {
            enabled: true,
            strategy: Strategy::Enforce,
            keystore: Some("/ks".into()),
            enclave_override: Some("/convoy/leader".into()),
        };
        for e in [e, SecurityEnv::OFF] {
            let vars = e.vars();
            let back = SecurityEnv::from_lookup(|k| vars.iter().find(|(n, _)| *n == k).and_then(|(_, v)| v.clone()));
            assert_eq!(back.expect("valid"), e);
        }
    }

    #[test]
    fn each_node_has_its_own_enclave_unless_overridden() {
        let ks = keystore_with("/convoy/follower_3", &ENCLAVE_FILES);
        let path = ks.path().to_str().expect("utf8");
        let e = env(&[("ROS_SECURITY_ENABLE", "true"), ("ROS_SECURITY_KEYSTORE", path)]).expect("ok");
        assert_eq!(
            e.decide("follower_3").expect("ok"),
            Secured::Enclave { name: "/convoy/follower_3".into(), dir: ks.path().join("enclaves/convoy/follower_3") }
        );
        let e = env(&[
            ("ROS_SECURITY_ENABLE", "true"),
            ("ROS_SECURITY_KEYSTORE", path),
            ("ROS_SECURITY_ENCLAVE_OVERRIDE", "/convoy/follower_3"),
        ])
        .expect("ok");
        assert!(
            matches!(e.decide("follower_2").expect("ok"), Secured::Enclave { name, .. } if name == "/convoy/follower_3")
        );
    }

    #[test]
    fn missing_credentials_refuse_under_enforce_and_warn_under_permissive_naming_the_file() {
        let ks = keystore_with("/convoy/plant", &ENCLAVE_FILES[..5]);
        let path = ks.path().to_str().expect("utf8");
        let on = [("ROS_SECURITY_ENABLE", "true"), ("ROS_SECURITY_KEYSTORE", path)];
        let enforce = env(&[on[0], on[1], ("ROS_SECURITY_STRATEGY", "Enforce")]).expect("ok");
        let e = enforce.decide("plant").expect_err("refused").to_string();
        assert!(e.contains("enclaves/convoy/plant/permissions.p7s") && e.contains("Enforce"), "{e}");
        let e = env(&[("ROS_SECURITY_ENABLE", "true"), ("ROS_SECURITY_STRATEGY", "Enforce")])
            .expect("ok")
            .decide("plant")
            .expect_err("no keystore")
            .to_string();
        assert!(e.contains("ROS_SECURITY_KEYSTORE"), "{e}");
        match env(&on).expect("ok").decide("plant").expect("permissive") {
            Secured::Unsecured(w) => assert!(w.contains("permissions.p7s") && w.contains("UNSECURED"), "{w}"),
            other => panic!("{other:?}"),
        }
    }
}
