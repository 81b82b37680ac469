//! Motion-capture sessions (plain data, no GPU): `session.ron` and the marker files it points
//! to, C3D and TRC, both written and read here.

pub mod c3d;
#[allow(clippy::module_inception)]
pub mod session;
pub mod trc;
pub mod truth;

pub use c3d::{read_c3d, write_c3d, C3dError, MarkerData};
pub use session::{
    BitePlane, CameraCalibration, Configuration, MarkerRadius, Session, SessionError, Units,
};
pub use trc::{read_trc, write_trc, TrcError};
pub use truth::{HeadMotion, TruthConfiguration, TruthFile};
