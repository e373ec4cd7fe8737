//! serde for the fixed-size nalgebra matrices and vectors in the controller's state, as flat
//! column-major arrays of `f64` (`#[serde(with = "serde_matrix")]`). nalgebra's own serde
//! feature would do the same, at the price of rebuilding every crate that depends on nalgebra.

use nalgebra::SMatrix;
use serde::de::Error as _;
use serde::{Deserialize, Deserializer, Serializer};

/// Serialize `m` as its `R·C` elements, column by column.
///
/// # Errors
/// The serializer's.
pub fn serialize<S: Serializer, const R: usize, const C: usize>(m: &SMatrix<f64, R, C>, s: S) -> Result<S::Ok, S::Error> {
    s.collect_seq(m.as_slice())
}

/// Read back what [`serialize`] wrote.
///
/// # Errors
/// The deserializer's, or a sequence that is not `R·C` long.
pub fn deserialize<'de, D: Deserializer<'de>, const R: usize, const C: usize>(d: D) -> Result<SMatrix<f64, R, C>, D::Error> {
    let v = Vec::<f64>::deserialize(d)?;
    if v.len() != R * C {
        return Err(D::Error::invalid_length(v.len(), &format!("{} numbers for a {R}×{C} matrix", R * C).as_str()));
    }
    Ok(SMatrix::from_column_slice(&v))
}

/// The same for a pair of matrices, one per arm.
pub mod pair {
    use super::*;
    use serde::ser::SerializeTuple as _;

    /// Serialize both matrices, each as in [`super::serialize`].
    ///
    /// # Errors
    /// The serializer's.
    pub fn serialize<S: Serializer, const R: usize, const C: usize>(m: &[SMatrix<f64, R, C>; 2], s: S) -> Result<S::Ok, S::Error> {
        let mut t = s.serialize_tuple(2)?;
        for x in m {
            t.serialize_element(x.as_slice())?;
        }
        t.end()
    }

    /// Read back what [`serialize`] wrote.
    ///
    /// # Errors
    /// The deserializer's, or a matrix that is not `R·C` long.
    pub fn deserialize<'de, D: Deserializer<'de>, const R: usize, const C: usize>(d: D) -> Result<[SMatrix<f64, R, C>; 2], D::Error> {
        let [a, b] = <[Vec<f64>; 2]>::deserialize(d)?;
        let matrix = |v: Vec<f64>| {
            if v.len() == R * C {
                Ok(SMatrix::from_column_slice(&v))
            } else {
                Err(D::Error::invalid_length(v.len(), &format!("{} numbers for a {R}×{C} matrix", R * C).as_str()))
            }
        };
        Ok([matrix(a)?, matrix(b)?])
    }
}

#[cfg(test)]
mod tests {
    use nalgebra::{Matrix3x4, Vector3};
    use serde::{Deserialize, Serialize};

    #[derive(Debug, PartialEq, Serialize, Deserialize)]
    struct Holder {
        #[serde(with = "super")]
        m: Matrix3x4<f64>,
        #[serde(with = "super::pair")]
        v: [Vector3<f64>; 2],
    }

    #[test]
    fn round_trips_column_major_and_refuses_a_wrong_length() {
        let h = Holder { m: Matrix3x4::from_fn(|r, c| (10 * r + c) as f64 + 0.1), v: [Vector3::new(1.0, -2.0, 3.5), Vector3::zeros()] };
        let text = serde_json::to_string(&h).unwrap();
        assert!(text.starts_with(r#"{"m":[0.1,10.1,20.1,1.1,"#), "{text}");
        assert_eq!(serde_json::from_str::<Holder>(&text).unwrap(), h);
        let short = text.replacen("0.1,", "", 1);
        let err = serde_json::from_str::<Holder>(&short).unwrap_err().to_string();
        assert!(err.contains("12 numbers for a 3×4 matrix"), "{err}");
    }
}
