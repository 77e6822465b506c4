//! What a rule refuses, in the rules' own words: the kind of refusal, the sentence that says
//! what is wrong, and where (field, row, frame, byte). It knows nothing of HTTP; `http::error`
//! alone turns it into a status and a problem document.

/// Why a rule refuses.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RuleKind {
    /// The input does not parse at all (a JSON syntax error, a CSV without its header).
    Malformed,
    /// The input parses but breaks a rule (a value out of range, a field of the wrong shape).
    Invalid,
    /// The thing asked for does not exist.
    NotFound,
    /// The thing is not in a state that allows this (already approved, already exists).
    Conflict,
    /// Too many attempts or too much work queued by this client; retry after `retry_s`.
    TooMany { retry_s: u64 },
    /// Not now (a permit is taken, a dependency is down); retry after `retry_s`.
    Unavailable { retry_s: u64 },
    /// Who asks is not known (no token, a token expired).
    Unauthenticated,
    /// Who asks may not do this.
    Forbidden,
    /// The input comes in a format the service does not read.
    Unsupported,
    /// The input is larger than the limit, in bytes.
    TooLarge { limit: usize },
    /// A stored document broke an invariant (it no longer decodes): a fault of ours.
    Corrupt,
}

/// The refusal itself, boxed in [`RuleError`] so that results stay small.
#[derive(Debug, Clone)]
pub struct Refusal {
    pub kind: RuleKind,
    /// What exactly is wrong, naming the field, row and column, or frame.
    pub detail: String,
    /// The field, column or parameter at fault.
    pub field: Option<String>,
    /// The row (1-based, header = 1) or line at fault.
    pub row: Option<usize>,
    /// The frame (0-based) at fault.
    pub frame: Option<usize>,
    /// The byte offset at fault.
    pub byte: Option<usize>,
    /// Every reason, when a gate refuses for several.
    pub reasons: Vec<String>,
    /// The existing object a conflict is about.
    pub existing_id: Option<i64>,
}

/// A rule's refusal.
#[derive(Debug, Clone, thiserror::Error)]
#[error("{}", .0.detail)]
pub struct RuleError(pub Box<Refusal>);

impl std::ops::Deref for RuleError {
    type Target = Refusal;
    fn deref(&self) -> &Refusal {
        &self.0
    }
}

/// The result of a rule.
pub type RuleResult<T> = Result<T, RuleError>;

impl RuleError {
    pub fn new(kind: RuleKind, detail: impl Into<String>) -> Self {
        Self(Box::new(Refusal {
            kind,
            detail: detail.into(),
            field: None,
            row: None,
            frame: None,
            byte: None,
            reasons: Vec::new(),
            existing_id: None,
        }))
    }
    pub fn malformed(detail: impl Into<String>) -> Self {
        Self::new(RuleKind::Malformed, detail)
    }
    pub fn invalid(detail: impl Into<String>) -> Self {
        Self::new(RuleKind::Invalid, detail)
    }
    pub fn not_found(what: &str) -> Self {
        Self::new(RuleKind::NotFound, format!("{what} does not exist"))
    }
    pub fn conflict(detail: impl Into<String>) -> Self {
        Self::new(RuleKind::Conflict, detail)
    }
    pub fn too_many(detail: impl Into<String>, retry_s: u64) -> Self {
        let retry_s = retry_s.max(1);
        Self::new(RuleKind::TooMany { retry_s }, detail)
    }
    pub fn unavailable(detail: impl Into<String>, retry_s: u64) -> Self {
        let retry_s = retry_s.max(1);
        Self::new(RuleKind::Unavailable { retry_s }, detail)
    }
    pub fn unauthenticated(detail: impl Into<String>) -> Self {
        Self::new(RuleKind::Unauthenticated, detail)
    }
    pub fn forbidden(detail: impl Into<String>) -> Self {
        Self::new(RuleKind::Forbidden, detail)
    }
    pub fn unsupported(detail: impl Into<String>) -> Self {
        Self::new(RuleKind::Unsupported, detail)
    }
    pub fn too_large(limit: usize) -> Self {
        Self::new(
            RuleKind::TooLarge { limit },
            format!("the body exceeds the limit of {limit} bytes"),
        )
    }
    /// A stored document that no longer decodes; logged here, since its caller only learns
    /// that the service failed.
    pub fn corrupt(detail: impl std::fmt::Display) -> Self {
        tracing::error!("internal error: {detail}");
        Self::new(RuleKind::Corrupt, detail.to_string())
    }
    pub fn reasons(mut self, reasons: Vec<String>) -> Self {
        self.0.reasons = reasons;
        self
    }
    pub fn existing_id(mut self, id: i64) -> Self {
        self.0.existing_id = Some(id);
        self
    }
    pub fn field(mut self, field: impl Into<String>) -> Self {
        self.0.field = Some(field.into());
        self
    }
    pub fn row(mut self, row: usize) -> Self {
        self.0.row = Some(row);
        self
    }
    pub fn frame(mut self, frame: usize) -> Self {
        self.0.frame = Some(frame);
        self
    }
    pub fn byte(mut self, byte: usize) -> Self {
        self.0.byte = Some(byte);
        self
    }

    /// A JSON document that serde refused, with its line and column.
    pub fn json(e: &serde_json::Error) -> Self {
        Self::malformed(format!(
            "invalid JSON at line {}, column {}: {e}",
            e.line(),
            e.column()
        ))
        .row(e.line())
    }
}

/// Deserialises JSON naming where it fails: malformed with line and column for a syntax error,
/// invalid with the path (`samples[3].mag_nT`) for a value of the wrong shape.
pub fn from_json<T: serde::de::DeserializeOwned>(bytes: &[u8]) -> RuleResult<T> {
    let mut de = serde_json::Deserializer::from_slice(bytes);
    let value: T = serde_path_to_error::deserialize(&mut de).map_err(|e| {
        let path = e.path().to_string();
        let inner = e.into_inner();
        if inner.is_syntax() || inner.is_eof() {
            RuleError::json(&inner)
        } else {
            RuleError::invalid(format!("`{path}`: {inner}")).field(path)
        }
    })?;
    de.end().map_err(|e| RuleError::json(&e))?;
    Ok(value)
}

/// The estimator's refusals of its input (a telemetry row, a TLE line, a scenario key) are the
/// input's fault, with where.
impl From<estimator::Error> for RuleError {
    fn from(e: estimator::Error) -> Self {
        use estimator::Error as E;
        let base = Self::invalid(e.to_string());
        match e {
            E::BadTelemetry { row, column, .. } => base.row(row).field(column),
            E::BadTle { line, .. } => base.row(line as usize).field("tle"),
            E::BadScenario { key, .. } => base.field(key),
            _ => base,
        }
    }
}
