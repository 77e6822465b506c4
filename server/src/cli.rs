//! The `magops` command line. Every command prints its result on stdout and, on bad input,
//! one line `error: …` on stderr with a non-zero exit status.
use anyhow::{bail, Context, Result};
use clap::{Args, Parser, Subcommand};
use estimator::geomag::Coefficients;
use estimator::orbit::Tle;
use estimator::pipeline::{self, Options, Satellite};
use estimator::sim::{simulate, Scenario};
use estimator::telemetry::Telemetry;
use estimator::time::{decimal_year, parse_utc};
use serde_json::json;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(Parser, Debug)]
#[command(
    name = "magops",
    version,
    about = "MagOps: ground software for magnetically controlled satellites"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// IGRF-14 field at a point: geodetic (WGS-84) by default, geocentric with --geocentric.
    Field(FieldArgs),
    /// Run a simulation scenario and write STEM.csv, STEM.tle and STEM.truth.json.
    Simulate(SimulateArgs),
    /// Reconstruct one pass: calibration, batch attitude motion, gyro bias, EKF and smoother.
    Reconstruct(ReconstructArgs),
    /// Measurements: `magops bench accuracy` (Monte Carlo accuracy), `magops bench load` (mixed
    /// HTTP load).
    #[cfg(feature = "tools")]
    Bench(BenchArgs),
    /// Run the mission-control service (REST API, workers, dashboard).
    Serve(ServeArgs),
    /// Run reconstruction workers (and webhook delivery) only, on the database of `--db`:
    /// beside API-only instances (`serve --workers 0`) on one PostgreSQL database.
    Worker(ServeArgs),
    /// API tokens: `magops token create --db FILE --name NAME --role ROLE`.
    Token(TokenArgs),
    /// The database: `magops db copy --from sqlite://magops.db --to postgres://…` copies a
    /// mission into an empty database and verifies every table's count and hash.
    Db {
        #[command(subcommand)]
        what: DbWhat,
    },
    /// Propose control gains k_omega, k_a by closed-loop simulation (prints the figures as JSON).
    Gains {
        /// Satellite parameters (SAT.json); SiriusSat-1 by default.
        #[arg(long)]
        satellite: Option<PathBuf>,
        /// The orbit (TLE file).
        #[arg(long)]
        tle: PathBuf,
        /// Start of the simulated arc (UTC); the TLE epoch by default.
        #[arg(long)]
        from: Option<String>,
        /// 1σ of the magnetometer bias left after correction [nT].
        #[arg(long, default_value_t = 20.0)]
        residual_bias_nt: f64,
        /// 1σ of the gyro bias left after correction [deg/s].
        #[arg(long, default_value_t = 0.002)]
        residual_gyro_bias_dps: f64,
    },
    /// Predicted passes over a ground station (JSON).
    Passes {
        #[arg(long)]
        tle: PathBuf,
        /// Station geodetic latitude [deg].
        #[arg(long, allow_negative_numbers = true)]
        lat: f64,
        /// Station east longitude [deg].
        #[arg(long, allow_negative_numbers = true)]
        lon: f64,
        /// Station height [m].
        #[arg(long = "alt-m", allow_negative_numbers = true, default_value_t = 0.0)]
        alt_m: f64,
        /// Window start (UTC).
        #[arg(long)]
        from: String,
        /// Window length [h].
        #[arg(long, default_value_t = 24.0)]
        hours: f64,
        /// Minimum elevation [deg] (AOS/LOS at this mask).
        #[arg(long = "min-el", allow_negative_numbers = true, default_value_t = 0.0)]
        min_el: f64,
    },
    /// Uplink packages: `magops uplink decode FILE` (package, AX.25 frame or KISS frame).
    Uplink {
        #[command(subcommand)]
        what: UplinkWhat,
    },
    /// Exit 0 when the service at ADDR answers /healthz with 200 (for container health checks).
    Healthcheck {
        #[arg(long, env = "MAGOPS_ADDR", default_value = "127.0.0.1:8080")]
        addr: String,
    },
}

pub use crate::config::ServeArgs;

#[derive(Subcommand, Debug)]
pub enum UplinkWhat {
    /// Decode a file holding the raw bytes of a package, its AX.25 frame or its KISS frame.
    Decode { file: PathBuf },
}

#[derive(Subcommand, Debug)]
pub enum DbWhat {
    /// Copy every table (passes, uploads, runs, packages, audit, …) into an empty database of
    /// either backend, then compare each table's row count and hash on both sides.
    Copy {
        /// The database copied: a SQLite file, `sqlite://FILE` or `postgres://…`.
        #[arg(long)]
        from: String,
        /// The empty database it is copied into (created and migrated if needed).
        #[arg(long)]
        to: String,
    },
}

#[derive(Args, Debug)]
pub struct TokenArgs {
    #[command(subcommand)]
    pub what: TokenWhat,
}

#[derive(Subcommand, Debug)]
pub enum TokenWhat {
    /// Create a new root user (the first admin, or a script's) and print its token on the last
    /// line. Other users are created in the API and enrol with a one-time code; they descend
    /// from their creator's root, and the two-person rule needs a package's author and approver
    /// under two roots (docs/security.md, "Two-person rule").
    Create {
        #[arg(long, env = "MAGOPS_DB", default_value = crate::config::DEFAULT_DB)]
        db: String,
        #[arg(long)]
        name: String,
        #[arg(long, value_enum)]
        role: crate::db::Role,
        /// Lifetime of the token [days].
        #[arg(long, default_value_t = crate::config::DEFAULT_TOKEN_DAYS)]
        days: u32,
    },
}

#[derive(Args, Debug)]
pub struct ReconstructArgs {
    /// The pass's TLE (two or three lines).
    #[arg(long)]
    pub tle: PathBuf,
    /// The pass's telemetry CSV (CONVENTIONS.md).
    #[arg(long)]
    pub telemetry: PathBuf,
    /// Satellite parameters (SAT.json: inertia_kgm2, dipole_max_Am2, …); SiriusSat-1 by default.
    #[arg(long)]
    pub satellite: Option<PathBuf>,
    /// Write the result document here instead of stdout.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Hold the residual dipole at zero instead of estimating it where observable.
    #[arg(long)]
    pub no_dipole: bool,
    /// Hold the inertia at nominal instead of estimating its ratios where observable.
    #[arg(long)]
    pub no_inertia: bool,
}

#[cfg(feature = "tools")]
#[derive(Args, Debug)]
pub struct BenchArgs {
    #[command(subcommand)]
    pub what: BenchWhat,
}

#[cfg(feature = "tools")]
#[derive(Subcommand, Debug)]
pub enum BenchWhat {
    /// Monte Carlo over simulated passes: accuracy against truth and the Cramér–Rao bound.
    Accuracy(crate::tools::accuracy::AccuracyArgs),
    /// Mixed load against one `magops serve` (uploads, reruns, reads, plots, uplinks, approvals,
    /// audit): fails on any 5xx, prints requests per second and p50/p99 per route.
    Load(crate::tools::load::LoadArgs),
    /// Reconstruction runs per minute with one and two `magops worker` processes on one queue
    /// (SQLite, and PostgreSQL with `--pg`), and the pass page's requests per second.
    Queue(crate::tools::queue::QueueArgs),
}

#[derive(Args, Debug)]
pub struct FieldArgs {
    /// UTC time, RFC 3339 (e.g. 2019-08-06T10:00:00Z).
    #[arg(long)]
    pub time: String,
    /// Geodetic latitude [deg] (geodetic input).
    #[arg(
        long,
        allow_negative_numbers = true,
        required_unless_present = "geocentric"
    )]
    pub lat: Option<f64>,
    /// East longitude [deg].
    #[arg(long, allow_negative_numbers = true)]
    pub lon: f64,
    /// Height above the WGS-84 ellipsoid [km] (geodetic input).
    #[arg(
        long = "alt-km",
        allow_negative_numbers = true,
        required_unless_present = "geocentric"
    )]
    pub alt_km: Option<f64>,
    /// Take a geocentric point (--colat-deg, --lon, --radius-km); output is then geocentric
    /// north (−B_θ), east (B_φ) and down (−B_r).
    #[arg(long, conflicts_with_all = ["lat", "alt_km"])]
    pub geocentric: bool,
    /// Geocentric colatitude [deg].
    #[arg(long = "colat-deg", requires = "geocentric")]
    pub colat_deg: Option<f64>,
    /// Geocentric radius [km].
    #[arg(long = "radius-km", requires = "geocentric")]
    pub radius_km: Option<f64>,
}

#[derive(Args, Debug)]
pub struct SimulateArgs {
    /// Scenario JSON (CONVENTIONS.md, Simulation scenario file).
    pub scenario: PathBuf,
    /// Output stem: writes STEM.csv, STEM.tle and STEM.truth.json.
    #[arg(long)]
    pub out: PathBuf,
}

/// Entry point used by the binary.
pub fn main() -> ExitCode {
    let cli = Cli::parse();
    // A health check that fails says so with status 1 (what container runtimes expect); every
    // other failure is bad input or a refused operation, status 2.
    let failure = if matches!(cli.command, Command::Healthcheck { .. }) {
        1
    } else {
        2
    };
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            let chain: Vec<String> = e.chain().map(|c| c.to_string()).collect();
            eprintln!("error: {}", chain.join(": ").replace('\n', " "));
            ExitCode::from(failure)
        }
    }
}

pub fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Field(a) => {
            let out = field(&a)?;
            println!("{out}");
        }
        Command::Simulate(a) => simulate_to_files(&a.scenario, &a.out)?,
        Command::Reconstruct(a) => reconstruct_files(&a)?,
        #[cfg(feature = "tools")]
        Command::Bench(b) => match b.what {
            BenchWhat::Accuracy(a) => crate::tools::accuracy::accuracy(&a)?,
            BenchWhat::Load(a) => crate::tools::load::load(&a)?,
            BenchWhat::Queue(a) => crate::tools::queue::queue(&a)?,
        },
        Command::Serve(a) => serve(a)?,
        Command::Worker(a) => worker(a)?,
        Command::Healthcheck { addr } => healthcheck(&addr)?,
        Command::Gains {
            satellite,
            tle,
            from,
            residual_bias_nt,
            residual_gyro_bias_dps,
        } => {
            let sat = match satellite {
                Some(p) => read_satellite(&p)?,
                None => Satellite::siriussat1(),
            };
            let tle_text = std::fs::read_to_string(&tle)
                .with_context(|| format!("reading {}", tle.display()))?;
            let tle = Tle::parse(&tle_text).with_context(|| tle.display().to_string())?;
            let start = match from {
                Some(t) => parse_utc(&t).context("--from")?,
                None => tle.epoch(),
            };
            let mut spec = crate::domain::gains::spec(&sat);
            spec.residual_bias_sigma_nt = residual_bias_nt;
            spec.residual_gyro_bias_sigma_dps = residual_gyro_bias_dps;
            let t0 = std::time::Instant::now();
            let (best, sweep) = crate::domain::gains::design(tle, start, &spec)?;
            println!(
                "{}",
                serde_json::to_string_pretty(
                    &json!({"proposal": best, "design_seconds": t0.elapsed().as_secs_f64(), "simulated_s": spec.duration_s, "starts": spec.starts, "initial_rate_dps": spec.initial_rate_dps, "sweep": sweep})
                )?
            );
        }
        Command::Passes {
            tle,
            lat,
            lon,
            alt_m,
            from,
            hours,
            min_el,
        } => {
            let text = std::fs::read_to_string(&tle)
                .with_context(|| format!("reading {}", tle.display()))?;
            let tle = Tle::parse(&text).with_context(|| tle.display().to_string())?;
            let from = parse_utc(&from).context("--from")?;
            let station = estimator::passes::Station {
                lat_deg: lat,
                lon_deg: lon,
                alt_m,
                min_elevation_deg: min_el,
            };
            let passes = estimator::passes::predict_passes(&tle, &station, &from, hours)?;
            println!("{}", serde_json::to_string_pretty(&passes)?);
        }
        Command::Uplink {
            what: UplinkWhat::Decode { file },
        } => {
            let bytes =
                std::fs::read(&file).with_context(|| format!("reading {}", file.display()))?;
            let d = crate::radio::package::decode_any(&bytes)
                .with_context(|| file.display().to_string())?;
            println!(
                "{}",
                serde_json::to_string_pretty(
                    &json!({"layer": d.layer, "source": d.source, "destination": d.destination, "fields": crate::domain::uplinks::physical(&d.fields)})
                )?
            );
        }
        Command::Db {
            what: DbWhat::Copy { from, to },
        } => db_copy(&from, &to)?,
        Command::Token(t) => match t.what {
            TokenWhat::Create {
                db,
                name,
                role,
                days,
            } => {
                let rt = tokio::runtime::Builder::new_current_thread()
                    .enable_all()
                    .build()?;
                let name = crate::domain::users::checked_name(&name, "--name")
                    .map_err(|e| anyhow::anyhow!(e.detail.clone()))?;
                let token = rt.block_on(async {
                    let pool = crate::db::open(&db).await?;
                    let (user, token) = match crate::db::create_token(&pool, &name, role, days.max(1)).await {
                        Err(crate::db::DbError::Duplicate(_)) => bail!(
                            "user `{name}` exists: its owner revokes or enrols for tokens, nobody else gets one"
                        ),
                        other => other?,
                    };
                    pool.close().await;
                    eprintln!(
                        "token for {} ({}), a root account: whoever holds it holds every account it creates, and approves only packages of accounts under another root:",
                        user.name,
                        user.role.as_str()
                    );
                    anyhow::Ok(token)
                })?;
                println!("{token}");
            }
        },
    }
    Ok(())
}

/// `magops db copy`: copies, prints each table's rows and hash on both sides, and fails unless
/// they are equal.
fn db_copy(from: &str, to: &str) -> Result<()> {
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?;
    rt.block_on(async {
        let source = crate::db::open(from).await?;
        let target = crate::db::open(to).await?;
        let started = std::time::Instant::now();
        let copied = crate::db::copy::copy(&source, &target).await?;
        println!("{:<16} {:>9} {:>9}  sha256", "table", "from", "to");
        for (a, b) in copied.from.iter().zip(&copied.to) {
            let mark = if a == b { "" } else { "  DIFFERS" };
            println!(
                "{:<16} {:>9} {:>9}  {}{mark}",
                a.table,
                a.rows,
                b.rows,
                &b.sha256[..16]
            );
        }
        source.close().await;
        target.close().await;
        if !copied.verified() {
            bail!("the copy differs from its source (see above)");
        }
        println!(
            "copied and verified {} rows in {:.1} s",
            copied.to.iter().map(|t| t.rows).sum::<u64>(),
            started.elapsed().as_secs_f64()
        );
        Ok(())
    })
}

fn check_range(name: &str, v: f64, lo: f64, hi: f64) -> Result<f64> {
    if !(v.is_finite() && (lo..=hi).contains(&v)) {
        bail!("--{name} {v} is outside {lo}..{hi}");
    }
    Ok(v)
}

/// The field as the JSON document `magops field` prints.
pub fn field(a: &FieldArgs) -> Result<serde_json::Value> {
    let t = parse_utc(&a.time).context("--time")?;
    let c = Coefficients::at(decimal_year(&t))?;
    let lon = check_range("lon", a.lon, -360.0, 360.0)?.to_radians();
    let f = if a.geocentric {
        let colat = check_range(
            "colat-deg",
            a.colat_deg
                .context("--colat-deg is required with --geocentric")?,
            0.0,
            180.0,
        )?;
        let r = check_range(
            "radius-km",
            a.radius_km
                .context("--radius-km is required with --geocentric")?,
            1000.0,
            1.0e6,
        )?;
        c.field_geocentric(r, colat.to_radians(), lon)?.ned()
    } else {
        let lat = check_range("lat", a.lat.context("--lat is required")?, -90.0, 90.0)?;
        let alt = check_range(
            "alt-km",
            a.alt_km.context("--alt-km is required")?,
            -100.0,
            1.0e5,
        )?;
        c.field_geodetic(lat.to_radians(), lon, alt)?
    };
    Ok(
        json!({"north_nT": f.north_nt, "east_nT": f.east_nt, "down_nT": f.down_nt, "total_nT": f.total_nt()}),
    )
}

fn with_suffix(stem: &Path, suffix: &str) -> PathBuf {
    let mut s = stem.as_os_str().to_owned();
    s.push(suffix);
    PathBuf::from(s)
}

/// `magops simulate`: reads a scenario, runs it, writes the three files.
pub fn simulate_to_files(scenario_path: &Path, stem: &Path) -> Result<()> {
    let text = std::fs::read_to_string(scenario_path)
        .with_context(|| format!("reading {}", scenario_path.display()))?;
    let raw: serde_json::Value = serde_json::from_str(&text)
        .with_context(|| format!("{} is not JSON", scenario_path.display()))?;
    let scenario: Scenario = serde_json::from_value(raw.clone())
        .with_context(|| format!("scenario {}", scenario_path.display()))?;
    let sim = simulate(&scenario)?;
    let truth = json!({"config": raw, "truth": sim.truth});
    let files = [
        (with_suffix(stem, ".csv"), sim.telemetry.to_csv()),
        (with_suffix(stem, ".tle"), sim.tle.to_three_line()),
        (
            with_suffix(stem, ".truth.json"),
            serde_json::to_string(&truth)?,
        ),
    ];
    for (path, body) in files {
        std::fs::write(&path, body).with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(())
}

/// Reads a `SAT.json`.
pub fn read_satellite(path: &Path) -> Result<Satellite> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let sat: Satellite = serde_json::from_str(&text)
        .with_context(|| format!("satellite file {}", path.display()))?;
    sat.validate()?;
    Ok(sat)
}

/// `magops reconstruct`.
pub fn reconstruct_files(a: &ReconstructArgs) -> Result<()> {
    let tle_text =
        std::fs::read_to_string(&a.tle).with_context(|| format!("reading {}", a.tle.display()))?;
    let tle = Tle::parse(&tle_text).with_context(|| a.tle.display().to_string())?;
    let csv = std::fs::read_to_string(&a.telemetry)
        .with_context(|| format!("reading {}", a.telemetry.display()))?;
    let telemetry =
        Telemetry::parse_csv(&csv).with_context(|| a.telemetry.display().to_string())?;
    let satellite = match &a.satellite {
        Some(p) => read_satellite(p)?,
        None => Satellite::siriussat1(),
    };
    let options = Options {
        estimate_residual_dipole: !a.no_dipole,
        estimate_inertia: !a.no_inertia,
        ..Options::default()
    };
    let report = pipeline::run(&telemetry, &tle, &satellite, &options, &mut |_| {})?;
    let body = serde_json::to_string(&report)?;
    match &a.out {
        Some(p) => std::fs::write(p, body).with_context(|| format!("writing {}", p.display()))?,
        None => println!("{body}"),
    }
    Ok(())
}

/// `magops serve`: the service until SIGINT or SIGTERM.
pub fn serve(a: ServeArgs) -> Result<()> {
    crate::logging::init();
    let config = a.config();
    let rt = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()?;
    let served = rt.block_on(async move {
        let listener = tokio::net::TcpListener::bind(&a.addr)
            .await
            .with_context(|| format!("binding {}", a.addr))?;
        // The banner comes once the database is migrated: a script (or a test) that waits for
        // it may then use the file at once (`magops token` on it would race the migrations).
        crate::db::open(&config.db_path).await?.close().await;
        let bound = listener.local_addr()?;
        println!("MagOps on http://{bound}");
        if let Some(path) = &a.ready_file {
            write_ready_file(path, &bound.to_string())?;
        }
        crate::run(config, listener, crate::startup::shutdown_signal()).await
    });
    // A run given up at shutdown may still be computing on a blocking thread: its run is back
    // in the queue, so the process does not wait for it.
    rt.shutdown_timeout(std::time::Duration::from_secs(1));
    served
}

/// Writes `addr` and a newline to `path` through a temporary file renamed into place, so that
/// a reader polling for the file never sees it half-written.
fn write_ready_file(path: &std::path::Path, addr: &str) -> Result<()> {
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".tmp");
    let tmp = std::path::PathBuf::from(tmp);
    std::fs::write(&tmp, format!("{addr}\n"))
        .and_then(|()| std::fs::rename(&tmp, path))
        .with_context(|| format!("writing the ready file {}", path.display()))
}

/// `magops worker`: the workers until SIGINT or SIGTERM.
pub fn worker(a: ServeArgs) -> Result<()> {
    crate::logging::init();
    let config = a.config();
    let rt = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()?;
    let worked = rt.block_on(async move {
        println!("MagOps worker on {}", redacted(&config.db_path));
        if let Some(path) = &a.ready_file {
            write_ready_file(path, &format!("worker {}", std::process::id()))?;
        }
        crate::startup::work(config, crate::startup::shutdown_signal()).await
    });
    rt.shutdown_timeout(std::time::Duration::from_secs(1));
    worked
}

/// A database URL without its password, for the log.
fn redacted(db: &str) -> String {
    match (db.find("://"), db.rfind('@')) {
        (Some(scheme), Some(at)) if at > scheme => {
            let auth = &db[scheme + 3..at];
            match auth.find(':') {
                Some(colon) => format!("{}{}:***{}", &db[..scheme + 3], &auth[..colon], &db[at..]),
                None => db.to_string(),
            }
        }
        _ => db.to_string(),
    }
}

/// A plain HTTP/1.0 GET of /healthz, so that the container image needs no curl.
fn healthcheck(addr: &str) -> Result<()> {
    use std::io::{Read, Write};
    let addr = addr.replace("0.0.0.0", "127.0.0.1");
    let target = std::net::ToSocketAddrs::to_socket_addrs(addr.as_str())
        .with_context(|| format!("`{addr}` is not HOST:PORT"))?
        .next()
        .with_context(|| format!("`{addr}` resolves to nothing"))?;
    let mut stream =
        std::net::TcpStream::connect_timeout(&target, std::time::Duration::from_secs(3))
            .with_context(|| format!("unhealthy: connecting to {addr}"))?;
    stream.set_read_timeout(Some(std::time::Duration::from_secs(3)))?;
    stream.write_all(format!("GET /healthz HTTP/1.0\r\nHost: {addr}\r\n\r\n").as_bytes())?;
    let mut response = String::new();
    stream.read_to_string(&mut response)?;
    let status = response.lines().next().unwrap_or("");
    if status.split_whitespace().nth(1) == Some("200") {
        println!("healthy");
        Ok(())
    } else {
        bail!("unhealthy: {status}")
    }
}
