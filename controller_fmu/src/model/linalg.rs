//! A small dense Cholesky factorisation for fixed sizes. nalgebra's generic `Cholesky` costs
//! ~150 ns for a 7×7 factor and ~600 ns for a 6×6 inverse on the target machine; these plain
//! row-major loops, with reciprocal pivots and the right-hand sides processed side by side, are
//! several times faster and keep `Arm::state` + `task_space` within budget.
//!
//! [`FixedCholesky`] is the same factorisation in nalgebra's order of operations, for the
//! controller's hybrid law, whose outputs are nalgebra's bit for bit.

use nalgebra::SMatrix;

/// The Cholesky factor `A = L Lᵀ` of a symmetric positive definite N×N matrix.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct Cholesky<const N: usize> {
    /// L, row-major: `l[i][k]`, zero above the diagonal.
    l: [[f64; N]; N],
    /// `1 / L_ii`.
    inv_diag: [f64; N],
}

impl<const N: usize> Cholesky<N> {
    /// Factors A, reading only its lower triangle; `None` if A is not positive definite or not
    /// finite.
    pub(super) fn new(a: &SMatrix<f64, N, N>) -> Option<Self> {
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
    pub(super) fn nan() -> Self {
        Self { l: [[f64::NAN; N]; N], inv_diag: [f64::NAN; N] }
    }

    /// `L⁻¹ B` (forward substitution).
    pub(super) fn solve_lower<const C: usize>(&self, b: &SMatrix<f64, N, C>) -> SMatrix<f64, N, C> {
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
    pub(super) fn solve_lower_transpose<const C: usize>(&self, b: &SMatrix<f64, N, C>) -> SMatrix<f64, N, C> {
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
    pub(super) fn solve<const C: usize>(&self, b: &SMatrix<f64, N, C>) -> SMatrix<f64, N, C> {
        self.solve_lower_transpose(&self.solve_lower(b))
    }

    /// `A⁻¹ = L⁻ᵀ L⁻¹`, exactly symmetric.
    pub(super) fn inverse(&self) -> SMatrix<f64, N, N> {
        let l_inv = self.solve_lower(&SMatrix::<f64, N, N>::identity());
        let inv = l_inv.transpose() * l_inv;
        (inv + inv.transpose()) * 0.5
    }
}

/// The Cholesky factor `A = L Lᵀ` of a symmetric positive definite N×N matrix, computed and
/// applied in `nalgebra::Cholesky`'s order of operations (0.35: each column updated by axpys of
/// the previous ones and divided by its pivot; forward substitution by axpys, back substitution
/// by dot products summed from zero), so its results are nalgebra's bit for bit, on fixed-size
/// arrays instead of nalgebra's dynamically sized views (about a third of the instructions).
/// The controller's torques depend on these bits; [`Cholesky`] sums in another order.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FixedCholesky<const N: usize> {
    /// L, column-major: `l[j][i]` = L_ij, read only on and below the diagonal.
    l: [[f64; N]; N],
}

impl<const N: usize> FixedCholesky<N> {
    /// Factors A, reading only its lower triangle; `None` if A is not positive definite or not
    /// finite (as `nalgebra::Matrix::cholesky`).
    #[inline]
    pub fn new(a: &SMatrix<f64, N, N>) -> Option<Self> {
        let mut l = a.data.0;
        for j in 0..N {
            for k in 0..j {
                let factor = -l[k][j];
                let col_k = l[k];
                for i in j..N {
                    l[j][i] += factor * col_k[i];
                }
            }
            let diag = l[j][j];
            // nalgebra: refused if zero, else `try_sqrt` (refused below zero and for NaN).
            if diag.is_nan() || diag <= 0.0 {
                return None;
            }
            let denom = diag.sqrt();
            l[j][j] = denom;
            for x in &mut l[j][j + 1..] {
                *x /= denom;
            }
        }
        Some(Self { l })
    }

    /// `A⁻¹ B` (`nalgebra::Cholesky::solve`).
    #[inline]
    pub fn solve<const C: usize>(&self, b: &SMatrix<f64, N, C>) -> SMatrix<f64, N, C> {
        let mut x = b.data.0;
        for column in &mut x {
            self.solve_column(column);
        }
        SMatrix::from_data(nalgebra::ArrayStorage(x))
    }

    /// `L⁻¹ B`, the forward substitution alone: with `Y = L⁻¹ Jᵀ`, `J A⁻¹ Jᵀ = Yᵀ Y`.
    #[inline]
    pub fn solve_lower<const C: usize>(&self, b: &SMatrix<f64, N, C>) -> SMatrix<f64, N, C> {
        let mut x = b.data.0;
        for column in &mut x {
            self.forward_column(column);
        }
        SMatrix::from_data(nalgebra::ArrayStorage(x))
    }

    /// `L⁻ᵀ Y`, the back substitution alone: `A⁻¹ B = L⁻ᵀ (L⁻¹ B)`.
    #[inline]
    pub fn solve_lower_transpose<const C: usize>(&self, y: &SMatrix<f64, N, C>) -> SMatrix<f64, N, C> {
        let mut x = y.data.0;
        for column in &mut x {
            self.back_column(column);
        }
        SMatrix::from_data(nalgebra::ArrayStorage(x))
    }

    /// `A⁻¹` (`nalgebra::Cholesky::inverse`: the solve of the identity).
    #[inline]
    pub fn inverse(&self) -> SMatrix<f64, N, N> {
        self.solve(&SMatrix::<f64, N, N>::identity())
    }

    /// `L⁻ᵀ L⁻¹ b` in place: nalgebra's `solve_lower_triangular_unchecked_mut`, then
    /// `ad_solve_lower_triangular_unchecked_mut`.
    #[inline]
    fn solve_column(&self, b: &mut [f64; N]) {
        self.forward_column(b);
        self.back_column(b);
    }

    /// `L⁻¹ b` in place.
    #[inline]
    fn forward_column(&self, b: &mut [f64; N]) {
        let l = &self.l;
        for i in 0..N {
            let coeff = b[i] / l[i][i];
            b[i] = coeff;
            for k in i + 1..N {
                b[k] += -coeff * l[i][k];
            }
        }
    }

    /// `L⁻ᵀ b` in place.
    #[inline]
    fn back_column(&self, b: &mut [f64; N]) {
        let l = &self.l;
        for i in (0..N).rev() {
            let mut dot = 0.0;
            for k in i + 1..N {
                dot += l[i][k] * b[k];
            }
            b[i] = (b[i] - dot) / l[i][i];
        }
    }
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

    /// The fixed-size factor, its solves and its inverse equal nalgebra's bit for bit, on 6×6
    /// and 7×7 matrices of very different conditioning (including ones with zeros), and it
    /// refuses what nalgebra refuses.
    #[test]
    fn fixed_cholesky_is_nalgebras_bit_for_bit() {
        fn check<const N: usize>(rng: &mut ChaCha8Rng) {
            for k in 0..500 {
                let mut b = SMatrix::<f64, N, N>::from_fn(|_, _| rng.random_range(-1.0..1.0));
                if k % 5 == 0 {
                    b[(N - 1, 0)] = 0.0;
                    b[(1, 1)] = 0.0;
                }
                let scale = 10f64.powi(rng.random_range(-6..6));
                let a = b * b.transpose() * scale + SMatrix::<f64, N, N>::identity() * 10f64.powi(rng.random_range(-9..0));
                let ours = FixedCholesky::new(&a).expect("spd");
                let theirs = a.cholesky().expect("spd");
                let rhs = SMatrix::<f64, N, 6>::from_fn(|_, _| rng.random_range(-1.0..1.0));
                let bits = |m: &[f64]| m.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                assert_eq!(bits(ours.solve(&rhs).as_slice()), bits(theirs.solve(&rhs).as_slice()));
                let v = SMatrix::<f64, N, 1>::from_fn(|_, _| rng.random_range(-1.0..1.0));
                assert_eq!(bits(ours.solve(&v).as_slice()), bits(theirs.solve(&v).as_slice()));
                assert_eq!(bits(ours.inverse().as_slice()), bits(theirs.inverse().as_slice()));
                // The two halves of the solve, one after the other, are the solve.
                assert_eq!(bits(ours.solve_lower_transpose(&ours.solve_lower(&rhs)).as_slice()), bits(ours.solve(&rhs).as_slice()));
            }
            let mut bad = SMatrix::<f64, N, N>::identity();
            for x in [-1.0, 0.0, -0.0, f64::NAN] {
                bad[(N - 1, N - 1)] = x;
                assert_eq!(FixedCholesky::new(&bad).is_none(), bad.cholesky().is_none(), "{x}");
                assert!(FixedCholesky::new(&bad).is_none());
            }
        }
        let mut rng = ChaCha8Rng::seed_from_u64(51);
        check::<6>(&mut rng);
        check::<7>(&mut rng);
    }
}
