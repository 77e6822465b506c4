//! The plots of a run, as the dashboard learns them.
use crate::plots;
use serde::Serialize;
use utoipa::ToSchema;

/// The plots of `GET /api/v1/runs/{id}/plots/{name}.svg`, in the dashboard's order. The one
/// list: the route, the renderer and the dashboard (through `/api/v1/meta`) all take it from here.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum PlotName {
    FieldMagnitude,
    FieldComponents,
    UnitVectors,
    Residuals,
    Quaternion,
    AngularVelocity,
    EkfBias,
    AttitudeSigma,
}

impl From<plots::PlotName> for PlotName {
    fn from(p: plots::PlotName) -> Self {
        match p {
            plots::PlotName::FieldMagnitude => PlotName::FieldMagnitude,
            plots::PlotName::FieldComponents => PlotName::FieldComponents,
            plots::PlotName::UnitVectors => PlotName::UnitVectors,
            plots::PlotName::Residuals => PlotName::Residuals,
            plots::PlotName::Quaternion => PlotName::Quaternion,
            plots::PlotName::AngularVelocity => PlotName::AngularVelocity,
            plots::PlotName::EkfBias => PlotName::EkfBias,
            plots::PlotName::AttitudeSigma => PlotName::AttitudeSigma,
        }
    }
}
