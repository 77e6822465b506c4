//! Roles, permissions, users and their tokens as the API shows them.
use crate::db;
use crate::domain::roles;
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// Roles, each with the rights of those before it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "lowercase")]
pub enum Role {
    Viewer,
    Operator,
    Approver,
    Admin,
}

impl From<roles::Role> for Role {
    fn from(r: roles::Role) -> Self {
        match r {
            roles::Role::Viewer => Role::Viewer,
            roles::Role::Operator => Role::Operator,
            roles::Role::Approver => Role::Approver,
            roles::Role::Admin => Role::Admin,
        }
    }
}

impl From<Role> for roles::Role {
    fn from(r: Role) -> Self {
        match r {
            Role::Viewer => roles::Role::Viewer,
            Role::Operator => roles::Role::Operator,
            Role::Approver => roles::Role::Approver,
            Role::Admin => roles::Role::Admin,
        }
    }
}

/// What a role may do, for the dashboard (which hides what the caller cannot use; the server
/// checks every call on its own).
#[derive(Debug, Clone, Copy, Serialize, ToSchema)]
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

impl From<roles::Permissions> for Permissions {
    fn from(p: roles::Permissions) -> Self {
        Self {
            view: p.view,
            operate: p.operate,
            approve: p.approve,
            administer: p.administer,
        }
    }
}

/// The authenticated caller.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct User {
    pub id: i64,
    pub name: String,
    pub role: Role,
}

impl From<db::User> for User {
    fn from(u: db::User) -> Self {
        let db::User { id, name, role } = u;
        Self {
            id,
            name,
            role: role.into(),
        }
    }
}

/// A user as listed.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct UserRow {
    pub id: i64,
    pub name: String,
    pub role: Role,
    pub created_at: String,
    /// Who created the user (none for `magops token create`).
    pub created_by: Option<String>,
    /// The root account (made on the host) the user descends from, itself for a root: the
    /// two-person rule needs author and approver under two different roots.
    pub root: Option<String>,
    pub disabled_at: Option<String>,
}

impl From<db::users::UserRow> for UserRow {
    fn from(u: db::users::UserRow) -> Self {
        let db::users::UserRow {
            id,
            name,
            role,
            created_at,
            created_by,
            root,
            disabled_at,
        } = u;
        Self {
            id,
            name,
            role: role.into(),
            created_at,
            created_by,
            root,
            disabled_at,
        }
    }
}

/// A token as listed (never its secret).
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct TokenRow {
    pub id: i64,
    pub user_id: i64,
    pub label: Option<String>,
    pub created_at: String,
    pub expires_at: Option<String>,
    pub revoked_at: Option<String>,
    /// The station a per-station token posts SiDS telemetry for (it may do nothing else).
    pub station_id: Option<i64>,
}

impl From<db::users::TokenRow> for TokenRow {
    fn from(t: db::users::TokenRow) -> Self {
        let db::users::TokenRow {
            id,
            user_id,
            label,
            created_at,
            expires_at,
            revoked_at,
            station_id,
        } = t;
        Self {
            id,
            user_id,
            label,
            created_at,
            expires_at,
            revoked_at,
            station_id,
        }
    }
}
