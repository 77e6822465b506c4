//! The rules of users and tokens: what a name may be, who may see or revoke a token, and what
//! an admin may not do to itself.
use crate::domain::roles::Role;
use crate::domain::{RuleError, RuleResult};

/// Longest user name or token label [characters].
pub const NAME_MAX: usize = 64;

/// A user name or token label, trimmed: 1–64 characters, none a control character (a name is
/// written into the audit, the dashboard and exports as given). `magops token create` checks
/// its `--name` with it too.
pub fn checked_name(name: &str, field: &str) -> RuleResult<String> {
    let name = name.trim();
    if name.is_empty() || name.chars().count() > NAME_MAX || name.chars().any(char::is_control) {
        return Err(RuleError::invalid(format!(
            "`{field}` must be 1–{NAME_MAX} printable characters"
        ))
        .field(field));
    }
    Ok(name.to_string())
}

/// Refuses unless the caller (`caller_id`, of `caller_role`) is the user `id` or an admin.
pub fn self_or_admin(caller_id: i64, caller_role: Role, id: i64) -> RuleResult<()> {
    if caller_id == id || caller_role >= Role::Admin {
        Ok(())
    } else {
        Err(RuleError::forbidden(format!(
            "only user {id} or an admin may see or revoke its tokens"
        )))
    }
}

/// An admin may not disable or demote itself, so that one mistake cannot lock everyone out.
pub fn check_own_change(
    admin_id: i64,
    id: i64,
    disabled: Option<bool>,
    role: Option<Role>,
) -> RuleResult<()> {
    if id == admin_id && (disabled == Some(true) || role.is_some_and(|r| r != Role::Admin)) {
        return Err(RuleError::conflict(
            "an admin cannot disable or demote itself",
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_trimmed_printable_and_bounded() {
        assert_eq!(checked_name("  anna ", "name").unwrap(), "anna");
        for bad in ["", "   ", "a\u{1b}b", &"x".repeat(NAME_MAX + 1)] {
            let e = checked_name(bad, "label").unwrap_err();
            assert_eq!(e.field.as_deref(), Some("label"), "{bad:?}");
        }
        assert!(checked_name(&"é".repeat(NAME_MAX), "name").is_ok());
    }

    #[test]
    fn tokens_are_their_owners_and_admins_and_an_admin_keeps_itself() {
        assert!(self_or_admin(2, Role::Operator, 2).is_ok());
        let e = self_or_admin(2, Role::Operator, 3).unwrap_err();
        assert_eq!(e.kind, crate::domain::RuleKind::Forbidden);
        assert!(e.detail.contains("only user 3 or an admin"), "{}", e.detail);
        assert!(self_or_admin(1, Role::Admin, 3).is_ok());
        for (disabled, role) in [(Some(true), None), (None, Some(Role::Viewer))] {
            let e = check_own_change(1, 1, disabled, role).unwrap_err();
            assert_eq!(e.kind, crate::domain::RuleKind::Conflict);
            assert_eq!(e.detail, "an admin cannot disable or demote itself");
        }
        assert!(check_own_change(1, 1, Some(false), Some(Role::Admin)).is_ok());
        assert!(check_own_change(1, 2, Some(true), Some(Role::Viewer)).is_ok());
    }
}
