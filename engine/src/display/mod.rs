//! Display: overflow control and encoding of the linear image for output (DESIGN 5).

pub mod overflow;
pub mod srgb;
