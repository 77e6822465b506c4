//! Roles, each with the rights of those before it: viewer < operator < approver < admin.
use serde::{Deserialize, Serialize};
use std::str::FromStr;

/// Roles, each with the rights of those before it.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize, clap::ValueEnum,
)]
#[serde(rename_all = "lowercase")]
pub enum Role {
    Viewer,
    Operator,
    Approver,
    Admin,
}

/// What a role may do, for the dashboard (which hides what the caller cannot use; the server
/// checks every call on its own).
#[derive(Debug, Clone, Copy)]
pub struct Permissions {
    /// Read everything.
    pub view: bool,
    /// Create satellites, stations and TLEs, upload passes, queue runs, build and send uplinks.
    pub operate: bool,
    /// Approve another person's uplink.
    pub approve: bool,
    /// Create users and tokens.
    pub administer: bool,
}

impl Role {
    /// Every role, lowest first.
    pub const ALL: [Role; 4] = [Role::Viewer, Role::Operator, Role::Approver, Role::Admin];

    pub fn as_str(self) -> &'static str {
        match self {
            Role::Viewer => "viewer",
            Role::Operator => "operator",
            Role::Approver => "approver",
            Role::Admin => "admin",
        }
    }

    pub fn permissions(self) -> Permissions {
        Permissions {
            view: self >= Role::Viewer,
            operate: self >= Role::Operator,
            approve: self >= Role::Approver,
            administer: self >= Role::Admin,
        }
    }
}

impl std::fmt::Display for Role {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for Role {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Role::ALL
            .into_iter()
            .find(|r| r.as_str() == s)
            .ok_or_else(|| format!("unknown role `{s}` (viewer, operator, approver, admin)"))
    }
}
