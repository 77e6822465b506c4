//! The rules of the service, with no HTTP and no SQL: roles, satellites and stations as they
//! are accepted, run states and the comparison of two runs, uplink limits, the gate a run must
//! pass and the uplink state machine, and the gain design shared by the API and the CLI.
pub mod gains;
pub mod roles;
pub mod runs;
pub mod satellites;
pub mod stations;
pub mod uplinks;

use crate::error::{ApiError, ApiResult};
use crate::radio::Callsign;

/// An optional callsign field, validated and normalised (`rs13s-1` → `RS13S-1`); 422 naming
/// the field otherwise.
pub fn callsign_field(call: Option<String>) -> ApiResult<Option<String>> {
    call.map(|c| {
        Callsign::parse(&c)
            .map(|c| c.to_string())
            .map_err(|e| ApiError::unprocessable(e).field("callsign"))
    })
    .transpose()
}
