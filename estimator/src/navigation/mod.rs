//! Navigation: base-station corrections, rover double differences, least squares, the
//! Neyman–Pearson residual test and the rover filters (PVA and GNSS/INS).

pub mod corrections;
pub mod double_difference;
pub mod filter;
pub mod lsq;
pub mod outlier;
#[cfg(test)]
pub(crate) mod test_sky;
