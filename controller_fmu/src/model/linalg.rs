//! A small dense Cholesky factorisation for fixed sizes. nalgebra's generic `Cholesky` costs
//! ~150 ns for a 7×7 factor and ~600 ns for a 6×6 inverse on the target machine; these plain
//! row-major loops, with reciprocal pivots and the right-hand sides processed side by side, are
//! several times faster and keep `Arm::state` + `task_space` and the controller's hybrid law
//! within budget. They sum in another order than nalgebra, so their results differ from
//! nalgebra's in the last bits.

use nalgebra::SMatrix;

/// The Cholesky factor `A = L Lᵀ` of a symmetric positive definite N×N matrix.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Cholesky<const N: usize> {
    /// L, row-major: `l[i][k]`, zero above the diagonal.
    l: [[f64; N]; N],
    /// `1 / L_ii`.
    inv_diag: [f64; N],
}

impl<const N: usize> Cholesky<N> {
    /// Factors A, reading only its lower triangle; `None` if A is not positive definite or not
    /// finite.
    #[inline]
    pub fn new(a: &SMatrix<f64, N, N>) -> Option<Self> {
        let mut l = [[0.0; N]; N];
        let mut inv_diag = [0.0; N];
        for j in 0..N {
            let d = a[(j, j)] - dot(&l[j][..j], &l[j][..j]);
            if d.is_nan() || d <= 0.0 {
                return None;
            }
            let djj = d.sqrt();
            l[j][j] = djj;
            inv_diag[j] = 1.0 / djj;
            for i in j + 1..N {
                l[i][j] = (a[(i, j)] - dot(&l[i][..j], &l[j][..j])) * inv_diag[j];
            }
        }
        Some(Self { l, inv_diag })
    }

    /// A factor of NaNs: what a non-finite matrix factors into, so that NaN propagates.
    #[inline]
    pub fn nan() -> Self {
        Self { l: [[f64::NAN; N]; N], inv_diag: [f64::NAN; N] }
    }

    /// `L⁻¹ B` (forward substitution).
    #[inline]
    pub fn solve_lower<const C: usize>(&self, b: &SMatrix<f64, N, C>) -> SMatrix<f64, N, C> {
        let mut rows = to_rows(b);
        for i in 0..N {
            for k in 0..i {
                let lik = self.l[i][k];
                let row_k = rows[k];
                for (x, y) in rows[i].iter_mut().zip(row_k) {
                    *x -= lik * y;
                }
            }
            rows[i].iter_mut().for_each(|x| *x *= self.inv_diag[i]);
        }
        from_rows(&rows)
    }

    /// `L⁻ᵀ B` (back substitution).
    #[inline]
    pub fn solve_lower_transpose<const C: usize>(&self, b: &SMatrix<f64, N, C>) -> SMatrix<f64, N, C> {
        let mut rows = to_rows(b);
        for i in (0..N).rev() {
            for k in i + 1..N {
                let lki = self.l[k][i];
                let row_k = rows[k];
                for (x, y) in rows[i].iter_mut().zip(row_k) {
                    *x -= lki * y;
                }
            }
            rows[i].iter_mut().for_each(|x| *x *= self.inv_diag[i]);
        }
        from_rows(&rows)
    }

    /// `A⁻¹ B`.
    #[inline]
    pub fn solve<const C: usize>(&self, b: &SMatrix<f64, N, C>) -> SMatrix<f64, N, C> {
        self.solve_lower_transpose(&self.solve_lower(b))
    }

    /// `A⁻¹ = L⁻ᵀ L⁻¹`, exactly symmetric.
    #[inline]
    pub fn inverse(&self) -> SMatrix<f64, N, N> {
        let l_inv = self.solve_lower(&SMatrix::<f64, N, N>::identity());
        let inv = l_inv.transpose() * l_inv;
        (inv + inv.transpose()) * 0.5
    }
}

/// `Yᵀ Y`, exactly symmetric: the lower triangle by dot products of Y's columns, mirrored
/// (with `Y = L⁻¹ Jᵀ`, `J A⁻¹ Jᵀ = Yᵀ Y`).
#[inline]
pub fn gram<const N: usize, const C: usize>(y: &SMatrix<f64, N, C>) -> SMatrix<f64, C, C> {
    let columns = &y.data.0;
    let mut g = SMatrix::<f64, C, C>::zeros();
    for j in 0..C {
        for i in j..C {
            let v = dot(&columns[i], &columns[j]);
            g[(i, j)] = v;
            g[(j, i)] = v;
        }
    }
    g
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

fn to_rows<const N: usize, const C: usize>(b: &SMatrix<f64, N, C>) -> [[f64; C]; N] {
    std::array::from_fn(|i| std::array::from_fn(|c| b[(i, c)]))
}

fn from_rows<const N: usize, const C: usize>(rows: &[[f64; C]; N]) -> SMatrix<f64, N, C> {
    SMatrix::from_fn(|i, c| rows[i][c])
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn cholesky_factor_solve_and_inverse() {
        let mut rng = ChaCha8Rng::seed_from_u64(50);
        for _ in 0..100 {
            let b = SMatrix::<f64, 7, 7>::from_fn(|_, _| rng.random_range(-1.0..1.0));
            let a = b * b.transpose() + SMatrix::<f64, 7, 7>::identity() * 0.1;
            let f = Cholesky::new(&a).expect("spd");
            let l = from_rows(&f.l);
            assert!((l * l.transpose() - a).amax() < 1e-13);
            assert_eq!(l.upper_triangle(), SMatrix::<f64, 7, 7>::from_diagonal(&l.diagonal()));
            let rhs = SMatrix::<f64, 7, 3>::from_fn(|_, _| rng.random_range(-1.0..1.0));
            assert!((l * f.solve_lower(&rhs) - rhs).amax() < 1e-12);
            assert!((l.transpose() * f.solve_lower_transpose(&rhs) - rhs).amax() < 1e-12);
            assert!((a * f.solve(&rhs) - rhs).amax() < 1e-10);
            let inv = f.inverse();
            assert!((a * inv - SMatrix::<f64, 7, 7>::identity()).amax() < 1e-10);
            assert_eq!(inv, inv.transpose());
        }
        let mut indefinite = SMatrix::<f64, 3, 3>::identity();
        indefinite[(2, 2)] = -1.0;
        assert!(Cholesky::new(&indefinite).is_none());
        indefinite[(2, 2)] = f64::NAN;
        assert!(Cholesky::new(&indefinite).is_none());
        assert!(Cholesky::<3>::nan().solve(&nalgebra::Vector3::new(1.0, 2.0, 3.0)).iter().all(|x| x.is_nan()));
    }

    #[test]
    fn gram_is_the_symmetric_transpose_product() {
        let mut rng = ChaCha8Rng::seed_from_u64(51);
        let y = SMatrix::<f64, 7, 6>::from_fn(|_, _| rng.random_range(-1.0..1.0));
        let g = gram(&y);
        assert_eq!(g, g.transpose());
        assert!((g - y.transpose() * y).amax() < 1e-14);
    }
}
