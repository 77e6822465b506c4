//! One fixture world for the end-to-end tests: the service on a fresh database with a user of
//! each role, SiriusSat-1 with its TLE and the Sirius station, and typed helpers that send a
//! request as one of those users and hand back the status and the JSON body to assert on.
use super::{client, db_arg, pool, preset, token, wait_run, Server};
use serde_json::{json, Value};

/// The roles a token may have.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Role {
    Admin,
    Operator,
    Approver,
    Viewer,
}

impl Role {
    pub fn as_str(self) -> &'static str {
        match self {
            Role::Admin => "admin",
            Role::Operator => "operator",
            Role::Approver => "approver",
            Role::Viewer => "viewer",
        }
    }
}

/// A user created by `magops token create`, with its bearer token.
pub struct User {
    pub name: String,
    pub role: Role,
    pub token: String,
}

impl User {
    /// Creates the user (a root account of its own) on the database at `db`.
    pub fn create(db: &std::path::Path, name: &str, role: Role) -> User {
        User {
            name: name.to_string(),
            role,
            token: token(db, name, role.as_str()),
        }
    }
}

/// The Sirius ground station as the tests create it.
pub fn sirius() -> Value {
    json!({"name": "Sirius", "lat_deg": 43.41, "lon_deg": 39.95, "alt_m": 30.0,
           "min_elevation_deg": 5.0, "callsign": "R2ANF"})
}

/// How the world's service runs.
pub enum Start<'a> {
    /// In this process, with the configuration changed by the function first.
    InProcess(Box<dyn FnOnce(&mut magops::Config) + 'a>),
    /// A `magops serve` child process with these extra arguments.
    Process(&'a [&'a str]),
}

pub struct World {
    pub s: Server,
    pub c: reqwest::Client,
    pub admin: User,
    pub operator: User,
    pub approver: User,
    /// A second approver (its own root account): the two-person rule wants one who did not
    /// author the package.
    pub approver2: User,
    pub viewer: User,
    sat: Option<i64>,
    station: Option<i64>,
}

impl World {
    /// The whole world, in process: users, SiriusSat-1 (created by the admin) and Sirius.
    pub async fn new(dir: &std::path::Path) -> World {
        Self::with(dir, |_| {}).await
    }

    /// [`World::new`] with the in-process configuration changed by `tune`.
    pub async fn with(dir: &std::path::Path, tune: impl FnOnce(&mut magops::Config)) -> World {
        let mut w = Self::users(dir, Start::InProcess(Box::new(tune)));
        w.add_mission().await;
        w
    }

    /// [`World::new`] on a `magops serve` process started with `extra` arguments.
    pub async fn process(dir: &std::path::Path, extra: &[&str]) -> World {
        let mut w = Self::users(dir, Start::Process(extra));
        w.add_mission().await;
        w
    }

    /// Only the users, in process with the default configuration: no satellite, no station.
    pub fn empty(dir: &std::path::Path) -> World {
        Self::users(dir, Start::InProcess(Box::new(|_| {})))
    }

    /// Only the users (created before the service starts), no satellite or station.
    pub fn users(dir: &std::path::Path, start: Start) -> World {
        let db = dir.join("world.db");
        let admin = User::create(&db, "admin", Role::Admin);
        let operator = User::create(&db, "oleg", Role::Operator);
        let approver = User::create(&db, "anna", Role::Approver);
        let approver2 = User::create(&db, "boris", Role::Approver);
        let viewer = User::create(&db, "vera", Role::Viewer);
        let s = match start {
            Start::InProcess(tune) => Server::in_process_with(&db, tune),
            Start::Process(extra) => Server::start(&db, extra),
        };
        World {
            s,
            c: client(),
            admin,
            operator,
            approver,
            approver2,
            viewer,
            sat: None,
            station: None,
        }
    }

    /// SiriusSat-1 from its preset and the Sirius station, both by the admin.
    pub async fn add_mission(&mut self) {
        self.sat = Some(preset(&self.c, &self.s, &self.admin.token).await);
        let (status, st) = self
            .post_json("/api/v1/stations", &sirius(), &self.admin)
            .await;
        assert_eq!(status, 201, "{st}");
        self.station = st["id"].as_i64();
    }

    /// SiriusSat-1's id.
    pub fn sat(&self) -> i64 {
        self.sat.expect("a world with its satellite")
    }

    /// The Sirius station's id.
    pub fn station(&self) -> i64 {
        self.station.expect("a world with its station")
    }

    pub fn url(&self, path: &str) -> String {
        self.s.url(path)
    }

    /// The `--db` argument of the world's database (a schema on PostgreSQL).
    pub fn db_arg(&self) -> String {
        db_arg(&self.s.db)
    }

    /// A pool on the world's database.
    pub async fn pool(&self) -> magops::db::Pool {
        pool(&self.s.db).await
    }

    /// Sends `req` as `who`: the status and the JSON body (`Null` when it has none).
    pub async fn send(&self, req: reqwest::RequestBuilder, who: &User) -> (u16, Value) {
        let r = req.bearer_auth(&who.token).send().await.expect("request");
        let status = r.status().as_u16();
        (status, r.json().await.unwrap_or(Value::Null))
    }

    pub async fn get(&self, path: &str, who: &User) -> (u16, Value) {
        self.send(self.c.get(self.url(path)), who).await
    }

    /// A GET as `who`: the status and the body's bytes.
    pub async fn get_bytes(&self, path: &str, who: &User) -> (u16, Vec<u8>) {
        let r = self
            .c
            .get(self.url(path))
            .bearer_auth(&who.token)
            .send()
            .await
            .expect("request");
        let status = r.status().as_u16();
        (status, r.bytes().await.expect("a body").to_vec())
    }

    /// A POST without a body.
    pub async fn post(&self, path: &str, who: &User) -> (u16, Value) {
        self.send(self.c.post(self.url(path)), who).await
    }

    pub async fn post_json(&self, path: &str, body: &Value, who: &User) -> (u16, Value) {
        self.send(self.c.post(self.url(path)).json(body), who).await
    }

    pub async fn patch_json(&self, path: &str, body: &Value, who: &User) -> (u16, Value) {
        self.send(self.c.patch(self.url(path)).json(body), who)
            .await
    }

    pub async fn delete(&self, path: &str, who: &User) -> (u16, Value) {
        self.send(self.c.delete(self.url(path)), who).await
    }

    /// Uploads a CSV pass of `sat` as `who`: the status and the answer (`pass_id`, `run_id`).
    pub async fn upload_to(&self, sat: i64, csv: String, who: &User) -> (u16, Value) {
        let req = self
            .c
            .post(self.url(&format!("/api/v1/satellites/{sat}/passes")))
            .header("content-type", "text/csv")
            .body(csv);
        self.send(req, who).await
    }

    /// Uploads a CSV pass of the world's satellite as the operator; the run it queued.
    pub async fn upload_csv(&self, csv: String) -> i64 {
        let (status, up) = self.upload_to(self.sat(), csv, &self.operator).await;
        assert!(status == 201 || status == 202, "{status}: {up}");
        up["run_id"].as_i64().unwrap_or_else(|| panic!("{up}"))
    }

    /// The run once finished (the queue driven for an in-process service).
    pub async fn run_of(&mut self, run: i64) -> Value {
        let admin = self.admin.token.clone();
        wait_run(&self.c, &mut self.s, &admin, run, 180).await
    }

    /// Uploads a pass of `sat` as the operator and gives its finished run.
    pub async fn finished_run(&mut self, sat: i64, csv: String) -> Value {
        let (_, up) = self.upload_to(sat, csv, &self.operator).await;
        let run = up["run_id"].as_i64().unwrap_or_else(|| panic!("{up}"));
        self.run_of(run).await
    }

    /// POSTs a draft uplink of `sat` as `who`: the status and the body.
    pub async fn draft_as(&self, sat: i64, body: &Value, who: &User) -> (u16, Value) {
        let path = format!("/api/v1/satellites/{sat}/uplinks");
        self.post_json(&path, body, who).await
    }

    /// A draft of the world's satellite from `run` with these gains, by `who`; its id.
    pub async fn draft(&self, run: i64, k_omega: f64, k_a: f64, who: &User) -> i64 {
        let body = json!({"run_id": run, "k_omega": k_omega, "k_a": k_a});
        let (status, u) = self.draft_as(self.sat(), &body, who).await;
        assert_eq!(status, 201, "{u}");
        u["id"].as_i64().unwrap()
    }

    /// `POST /uplinks/{id}/approve` as `who`: the status and the body.
    pub async fn approve(&self, id: i64, who: &User) -> (u16, Value) {
        self.post(&format!("/api/v1/uplinks/{id}/approve"), who)
            .await
    }
}
