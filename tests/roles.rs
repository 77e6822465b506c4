//! Every route × every caller, from the live OpenAPI document: each operation declares its
//! least role (`x-min-role`), and each caller gets what that role implies: anonymous and a
//! revoked token 401, a lower role 403, the role and higher neither (and never a 5xx), and a
//! cookie session with another site's Origin 403 on every write. A route without a declared
//! role fails here. Ids in paths are ones that do not exist (so nothing changes), except a
//! user's own token list.
use crate::common::*;
use serde_json::{json, Value};

const ROLES: [&str; 4] = ["viewer", "operator", "approver", "admin"];

fn rank(role: &str) -> usize {
    ["none", "viewer", "operator", "approver", "admin"]
        .iter()
        .position(|r| *r == role)
        .unwrap_or_else(|| panic!("unknown role `{role}`"))
}

/// A station's token, for the path of `POST /sids/{station_token}/telemetry`.
static STATION_TOKEN: std::sync::OnceLock<String> = std::sync::OnceLock::new();

struct Op {
    method: reqwest::Method,
    path: String,
    min_role: String,
}

fn operations(doc: &Value) -> Vec<Op> {
    let mut out = Vec::new();
    for (path, item) in doc["paths"].as_object().unwrap() {
        for (method, op) in item.as_object().unwrap() {
            let Ok(m) = method.to_uppercase().parse::<reqwest::Method>() else {
                continue;
            };
            let min_role = op["x-min-role"]
                .as_str()
                .unwrap_or_else(|| panic!("{method} {path} declares no x-min-role"));
            rank(min_role);
            out.push(Op {
                method: m,
                path: path.clone(),
                min_role: min_role.into(),
            });
        }
    }
    // The logout ends the session it is sent with: last, so the cookie column keeps it.
    out.sort_by_key(|o| o.path == "/api/v1/logout");
    out
}

fn concrete(path: &str, own_user_id: i64) -> String {
    if path == "/api/v1/users/{id}/tokens" {
        return path.replace("{id}", &own_user_id.to_string());
    }
    // The SiDS route by path authenticates by the station token in it alone (`none`: no
    // header, no cookie): every caller gets what the token allows.
    if let Some(token) = STATION_TOKEN.get() {
        if path.contains("{station_token}") {
            return path.replace("{station_token}", token);
        }
    }
    path.replace("{id}", "999999")
        .replace("{preset}", "no-such-preset")
        .replace("{file}", "field_magnitude.svg")
}

#[tokio::test(flavor = "multi_thread")]
async fn every_route_answers_every_role_as_its_declared_minimum_implies() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("roles.db");
    let tokens: Vec<String> = ROLES
        .iter()
        .map(|r| token(&db, &format!("user-{r}"), r))
        .collect();
    let revoked = token(&db, "gone", "admin");
    let s = Server::in_process(&db, None);
    let c = client();
    let doc = get_json(&c, &s, &tokens[0], "/api/v1/openapi.json").await;
    let ops = operations(&doc);
    assert_eq!(ops.len(), 76, "operations in the document");
    let station: Value = c
        .post(s.url("/api/v1/stations"))
        .bearer_auth(&tokens[3])
        .json(&json!({"name": "Roles", "lat_deg": 43.41, "lon_deg": 39.95, "alt_m": 30.0, "min_elevation_deg": 5.0, "callsign": "R2ROL"}))
        .json_value()
        .await;
    let issued: Value = c
        .post(s.url(&format!("/api/v1/stations/{}/tokens", station["id"])))
        .bearer_auth(&tokens[3])
        .json(&json!({}))
        .json_value()
        .await;
    STATION_TOKEN
        .set(issued["token"].as_str().unwrap().to_string())
        .unwrap();

    // Revoke one admin token (by its own holder).
    let me = get_json(&c, &s, &revoked, "/api/v1/me").await;
    let listed = get_json(
        &c,
        &s,
        &revoked,
        &format!("/api/v1/users/{}/tokens", me["id"]),
    )
    .await;
    let token_id = listed["items"][0]["id"].as_i64().unwrap();
    let r = c
        .delete(s.url(&format!("/api/v1/tokens/{token_id}")))
        .bearer_auth(&revoked)
        .status_code()
        .await;
    assert_eq!(r, 204);
    // A cookie session of the admin.
    let login = c
        .post(s.url("/api/v1/login"))
        .json(&json!({ "token": tokens[3] }))
        .send()
        .await
        .unwrap();
    assert_eq!(login.status(), 200);
    let cookie = login.headers()["set-cookie"].to_str().unwrap();
    let cookie = cookie.split(';').next().unwrap().to_string();

    let mut ids = Vec::new();
    for t in &tokens {
        ids.push(
            get_json(&c, &s, t, "/api/v1/me").await["id"]
                .as_i64()
                .unwrap(),
        );
    }
    let mut failures = Vec::new();
    let mut check = |who: &str, op: &Op, status: u16, want: &str| {
        let ok = match want {
            "401" => status == 401,
            "403" => status == 403,
            _ => status != 401 && status != 403 && status < 500,
        };
        if !ok {
            failures.push(format!(
                "{} {} (x-min-role {}) as {who}: {status}, expected {want}",
                op.method, op.path, op.min_role
            ));
        }
    };
    let allowed = "allowed (not 401/403, not 5xx)";
    for op in &ops {
        let public = op.min_role == "none";
        let url = s.url(&concrete(&op.path, 0));
        let status = c.request(op.method.clone(), &url).status_code().await;
        check(
            "anonymous",
            op,
            status,
            if public { allowed } else { "401" },
        );
        let status = c
            .request(op.method.clone(), &url)
            .bearer_auth(&revoked)
            .status_code()
            .await;
        check(
            "a revoked token",
            op,
            status,
            if public { allowed } else { "401" },
        );
        for (i, role) in ROLES.iter().enumerate() {
            let url = s.url(&concrete(&op.path, ids[i]));
            let status = c
                .request(op.method.clone(), &url)
                .bearer_auth(&tokens[i])
                .status_code()
                .await;
            let want = if rank(role) >= rank(&op.min_role) {
                allowed
            } else {
                "403"
            };
            check(role, op, status, want);
        }
        let write = !matches!(op.method, reqwest::Method::GET | reqwest::Method::HEAD);
        let status = c
            .request(op.method.clone(), s.url(&concrete(&op.path, ids[3])))
            .header("cookie", &cookie)
            .header("origin", "http://evil.example")
            .status_code()
            .await;
        let want = if public || !write { allowed } else { "403" };
        check("an admin cookie from another Origin", op, status, want);
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}
