//! Users, enrolment and tokens: an admin creates a user and gets a one-time enrolment code for
//! it, never a token; only the user, by spending the code, ever holds its token, so that an
//! admin cannot act as anyone else. The handlers, `magops token create` and the tests call
//! these.
use crate::app::AppResult;
use crate::db::{self, DbError, Role, User};
use crate::domain::users::{check_own_change, checked_name, self_or_admin};
use crate::domain::RuleError;

/// Creates user `name` of `role` on behalf of `admin` (an admin, checked by the caller) and a
/// one-time enrolment code valid `hours`: the user, the code and its expiry. An existing
/// name is a conflict: nobody gets a token for a user who exists.
pub async fn create(
    pool: &db::Pool,
    admin: &User,
    name: &str,
    role: Role,
    hours: u32,
) -> AppResult<(User, String, String)> {
    let name = checked_name(name, "name")?;
    match db::users::create_user(pool, admin.id, &name, role, hours).await {
        Err(DbError::Duplicate(_)) => Err(RuleError::conflict(format!(
            "user `{name}` exists; its tokens are its own (it enrols or asks for revocation)"
        ))
        .field("name")
        .into()),
        other => Ok(other?),
    }
}

/// Spends an enrolment code for the user's own token labelled `label`, valid `days`; `None`
/// when the code is spent, expired or unknown (the caller counts that as a failed login).
pub async fn enrol(
    pool: &db::Pool,
    code: &str,
    label: Option<&str>,
    days: u32,
) -> AppResult<Option<(User, String)>> {
    let label = label.map(|l| checked_name(l, "label")).transpose()?;
    Ok(db::users::enrol(pool, code.trim(), label.as_deref(), days).await?)
}

/// Revokes token `id` for `caller`, its owner or an admin: from then on it gives 401 and its
/// sessions end. Another user's token is not found, as a missing one is: token ids are not
/// told apart.
pub async fn revoke_token(pool: &db::Pool, caller: &User, id: i64) -> AppResult<()> {
    db::users::token_owner(pool, id)
        .await?
        .filter(|&owner| self_or_admin(caller.id, caller.role, owner).is_ok())
        .ok_or_else(|| RuleError::not_found(&format!("token {id}")))?;
    db::users::revoke_token(pool, caller.id, id).await?;
    Ok(())
}

/// Disables or enables user `id`, or changes its role, on behalf of `admin` (an admin, not the
/// user itself when that would lock it out).
pub async fn change(
    pool: &db::Pool,
    admin: &User,
    id: i64,
    disabled: Option<bool>,
    role: Option<Role>,
) -> AppResult<()> {
    check_own_change(admin.id, id, disabled, role)?;
    let found = match disabled {
        Some(d) => db::users::set_disabled(pool, admin.id, id, d).await?,
        None => true,
    } && match role {
        Some(r) => db::users::set_role(pool, admin.id, id, r).await?,
        None => true,
    };
    if !found {
        return Err(RuleError::not_found(&format!("user {id}")).into());
    }
    Ok(())
}
