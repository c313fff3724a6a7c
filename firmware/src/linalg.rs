//! Small dense linear algebra for fixed sizes: a Cholesky factorisation `A = L Lᵀ` that reports a
//! matrix that is not (numerically) positive definite instead of producing NaN, and solves with it.
//!
//! The test for positive definiteness is relative: pivot `k` must exceed
//! `tolerance · max_i A_ii`, where `tolerance` is [`default_tolerance`] (`100 ε` of the scalar:
//! 2.2·10⁻¹⁴ in f64, 1.2·10⁻⁵ in f32) unless given. A matrix whose smallest eigenvalue is below
//! that fraction of its largest diagonal element cannot be inverted meaningfully in that precision.

// Every index below is a loop counter bounded by the const dimension of the matrix it indexes.
#![allow(clippy::indexing_slicing)]

use nalgebra::{RealField, SMatrix, SVector};

/// A factorisation failed because the matrix is not positive definite.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct NotPositiveDefinite {
    /// Index of the first pivot that fell below the tolerance (0-based).
    pub pivot: usize,
}

/// `L̃⁻¹`, the inverse of the unit factor of a [`Cholesky`] (from [`Cholesky::invert_unit`]), as
/// rows; for solves that must not wait on substitutions ([`Cholesky::solve_by_inverse`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UnitInverse<S: RealField + Copy, const D: usize> {
    /// Rows of L̃⁻¹ (row i: entries 0..=i; the rest zero).
    rows: [[S; D]; D],
}

impl<S: RealField + Copy, const D: usize> UnitInverse<S, D> {
    /// A placeholder (all zeros, not an inverse) for [`Cholesky::invert_unit`] to replace.
    pub fn zeroed() -> Self {
        Self { rows: [[S::zero(); D]; D] }
    }
}

/// `100 ε` of the scalar type.
pub fn default_tolerance<S: RealField + Copy>() -> S {
    S::default_epsilon() * nalgebra::convert(100.0)
}

/// `Σ x_k y_k` over two equally long slices.
#[inline(always)]
fn dot<S: RealField + Copy>(x: &[S], y: &[S]) -> S {
    x.iter().zip(y).fold(S::zero(), |acc, (&a, &b)| acc + a * b)
}

/// Cholesky factorisation `A = L Lᵀ`, computed and kept as `A = L̃ D L̃ᵀ` (L̃ unit lower
/// triangular, D diagonal, `L = L̃ D^½`).
///
/// The square-root-free form takes the square roots off the critical path: pivot j waits for one
/// division by pivot j−1, not for a square root and a division; no solve with A needs a square
/// root either. L̃ is kept as rows (`l[i][k]`, `k < i`) so that every
/// inner loop runs over contiguous slices of known length.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Cholesky<S: RealField + Copy, const D: usize> {
    /// Rows of L̃ below the diagonal (the diagonal, 1, and the zeros above it are not read).
    l: [[S; D]; D],
    /// The pivots `d_k = L_kk²`.
    d: [S; D],
    /// `1 / d_k`.
    inv_d: [S; D],
}

impl<S: RealField + Copy, const D: usize> Cholesky<S, D> {
    /// Factors the symmetric matrix `a` (only its lower triangle is read) with the
    /// [`default_tolerance`].
    #[inline]
    pub fn new(a: &SMatrix<S, D, D>) -> Result<Self, NotPositiveDefinite> {
        Self::with_tolerance(a, default_tolerance())
    }

    /// A placeholder (all zeros, not a valid factor) for [`Cholesky::factor`] to fill in place.
    pub fn zeroed() -> Self {
        let zero = [S::zero(); D];
        Self { l: [zero; D], d: zero, inv_d: zero }
    }

    /// Factors `a`; pivot `k` must exceed `tolerance · max_i a_ii`.
    #[inline]
    pub fn with_tolerance(a: &SMatrix<S, D, D>, tolerance: S) -> Result<Self, NotPositiveDefinite> {
        let mut out = Self::zeroed();
        out.factor(a, tolerance)?;
        Ok(out)
    }

    /// Factors `a` into `self` (no copy of the factor); on an error `self` holds no valid factor.
    pub fn factor(&mut self, a: &SMatrix<S, D, D>, tolerance: S) -> Result<(), NotPositiveDefinite> {
        let mut scale = S::zero();
        for i in 0..D {
            let d = a[(i, i)];
            if !d.is_finite() {
                return Err(NotPositiveDefinite { pivot: i });
            }
            scale = scale.max(d);
        }
        let floor = tolerance * scale;
        // Right-looking (outer-product) order: pivot j is taken, then its column is subtracted from
        // the trailing triangle at once. The next pivot then waits for one division, one product
        // and one subtraction, not for a dot product over the columns before it.
        // `w` holds the trailing triangle, unscaled (`w[i][k]` for k ≤ i).
        let mut w = [[S::zero(); D]; D];
        for (i, wi) in w.iter_mut().enumerate() {
            for (k, wik) in wi[..=i].iter_mut().enumerate() {
                *wik = a[(i, k)];
            }
        }
        unrolled_for!(j in 0..D => {
            let d = w[j][j];
            // `!(d > floor)` also catches NaN.
            if !(d > floor) || !d.is_finite() {
                return Err(NotPositiveDefinite { pivot: j });
            }
            let inv = S::one() / d;
            self.d[j] = d;
            self.inv_d[j] = inv;
            for i in (j + 1)..D {
                let lij = w[i][j] * inv;
                self.l[i][j] = lij;
                // w_ik −= L̃_ij · (L̃_kj d_j), for j < k ≤ i (rows i and k of the same array).
                #[allow(clippy::needless_range_loop)]
                for k in (j + 1)..=i {
                    w[i][k] -= lij * w[k][j];
                }
            }
        });
        Ok(())
    }

    /// The factor `L = L̃ D^½`.
    pub fn l(&self) -> SMatrix<S, D, D> {
        SMatrix::from_fn(|i, k| match i.cmp(&k) {
            core::cmp::Ordering::Less => S::zero(),
            core::cmp::Ordering::Equal => self.d[k].sqrt(),
            core::cmp::Ordering::Greater => self.l[i][k] * self.d[k].sqrt(),
        })
    }

    /// The smallest pivot `L_kk²`: an upper bound on the smallest eigenvalue of `A`, and zero
    /// exactly when `A` is singular.
    pub fn min_pivot(&self) -> S {
        self.d.iter().fold(S::max_value().unwrap_or_else(S::one), |m, &d| m.min(d))
    }

    /// The pivots `d_k` of `A = L̃ D L̃ᵀ`.
    pub fn pivots(&self) -> &[S; D] {
        &self.d
    }

    /// `1 / d_k`.
    pub fn inverse_pivots(&self) -> &[S; D] {
        &self.inv_d
    }

    /// `L̃ x` (unit diagonal).
    #[inline]
    pub fn unit_mul(&self, x: &[S; D]) -> [S; D] {
        let mut out = *x;
        unrolled_for!(i in 0..D => {
            out[i] += dot(&self.l[i][..i], &x[..i]);
        });
        out
    }

    /// `L̃ y = b` in place (unit diagonal).
    #[inline]
    pub fn unit_forward(&self, b: &mut [S; D]) {
        unrolled_for!(i in 0..D => {
            b[i] -= dot(&self.l[i][..i], &b[..i]);
        });
    }

    /// `L̃ Y = B` in place for a block of rows (row i of B is `rows[i]`, C entries): each step
    /// subtracts whole rows, C entries at once.
    #[inline]
    pub fn unit_forward_rows<const C: usize>(&self, rows: &mut [[S; C]; D]) {
        for i in 1..D {
            let (done, rest) = rows.split_at_mut(i);
            if let Some(row) = rest.first_mut() {
                for (xk, &lik) in done.iter().zip(&self.l[i][..i]) {
                    for (r, &v) in row.iter_mut().zip(xk) {
                        *r -= lik * v;
                    }
                }
            }
        }
    }

    /// `L̃ᵀ x = y` in place (column-oriented: row i of L̃ is column i of L̃ᵀ).
    #[inline]
    pub fn unit_backward(&self, b: &mut [S; D]) {
        unrolled_for!(i in (0..D).rev() => {
            let x = b[i];
            for (bk, &lik) in b[..i].iter_mut().zip(&self.l[i][..i]) {
                *bk -= lik * x;
            }
        });
    }

    /// Solves `A x = b` in place.
    pub fn solve_in_place(&self, b: &mut SVector<S, D>) {
        let mut x: [S; D] = (*b).into();
        self.unit_forward(&mut x);
        for (xk, &inv) in x.iter_mut().zip(&self.inv_d) {
            *xk *= inv;
        }
        self.unit_backward(&mut x);
        *b = x.into();
    }

    /// The Gram matrix `G = B A⁻¹ Bᵀ` of a block given transposed as a Jacobian is
    /// (`J M⁻¹ Jᵀ`), into `gram`: with `X̃ = L̃⁻¹ Bᵀ` (the unit factor: no square roots),
    /// `G = X̃ᵀ D⁻¹ X̃ = Σ_i X̃_iᵀ X̃_i / d_i`, one row of X̃ at a time (each row's C entries at once),
    /// the sums of the upper triangle mirrored into the lower (G is symmetric to the last bit).
    pub fn inverse_gram<const C: usize>(&self, bt: &SMatrix<S, C, D>, gram: &mut SMatrix<S, C, C>) {
        self.inverse_gram_rows(bt, gram, &mut [[S::zero(); C]; D]);
    }

    /// [`Cholesky::inverse_gram`], keeping the rows of `X̃ = L̃⁻¹ Bᵀ` in `rows` (row i of X̃ is
    /// `rows[i]`): with them `G = X̃ᵀ D⁻¹ X̃` can be used again without a solve.
    #[inline(always)]
    pub fn inverse_gram_rows<const C: usize>(
        &self,
        bt: &SMatrix<S, C, D>,
        gram: &mut SMatrix<S, C, C>,
        rows: &mut [[S; C]; D],
    ) {
        // First all of X̃ by forward substitution (each row's C entries at once), then the upper
        // triangle of G a row at a time, each row's sums over X̃'s rows kept in registers. (Summing
        // during the substitution kept the 21 sums in an array, stored and reloaded per row of X̃.)
        unrolled_for!(i in 0..D => {
            let mut row: [S; C] = core::array::from_fn(|c| bt[(c, i)]);
            for (xk, &lik) in rows[..i].iter().zip(&self.l[i][..i]) {
                for (r, &v) in row.iter_mut().zip(xk) {
                    *r -= lik * v;
                }
            }
            rows[i] = row;
        });
        let mut columns = [[S::zero(); C]; C];
        unrolled_for!(a in 0..C => {
            let mut sums = [S::zero(); C];
            for (row, &inv) in rows.iter().zip(&self.inv_d) {
                let ra = row[a] * inv;
                for (g, &rb) in sums[a..].iter_mut().zip(&row[a..]) {
                    *g += ra * rb;
                }
            }
            columns[a] = sums;
        });
        *gram = SMatrix::from_fn(|r, c| if r <= c { columns[r][c] } else { columns[c][r] });
    }

    /// `A⁻¹ b`.
    pub fn solve(&self, b: &SVector<S, D>) -> SVector<S, D> {
        let mut x = *b;
        self.solve_in_place(&mut x);
        x
    }

    /// `A⁻¹ B` for a block of `C` right-hand sides.
    pub fn solve_matrix<const C: usize>(&self, b: &SMatrix<S, D, C>) -> SMatrix<S, D, C> {
        let mut x = *b;
        for c in 0..C {
            let mut col: SVector<S, D> = x.column(c).into_owned();
            self.solve_in_place(&mut col);
            x.set_column(c, &col);
        }
        x
    }

    /// A lower bound of the smallest eigenvalue of `A`: `1 / trace(A⁻¹) = 1 / ‖L⁻¹‖²_F`, within a
    /// factor D of it (`λ_min / D ≤ bound ≤ λ_min`). Smooth in A and cheap (one triangular
    /// inverse, D³/6 multiply-adds), so a damping scheduled on it fades in smoothly.
    pub fn smallest_eigenvalue_bound(&self) -> S {
        self.invert_unit(&mut UnitInverse::zeroed())
    }

    /// `L̃⁻¹` into `inverse` (for [`Cholesky::solve_by_inverse`]; every entry written) and, from
    /// it, the bound of [`Cholesky::smallest_eigenvalue_bound`]:
    /// `‖L⁻¹‖²_F = Σ_i ‖row i of L̃⁻¹‖² / d_i`.
    pub fn invert_unit(&self, inverse: &mut UnitInverse<S, D>) -> S {
        // X = L̃⁻¹ row by row: X_ic = δ_ic − Σ_{c≤k<i} L̃_ik X_kc.
        let x = &mut inverse.rows;
        let mut sum = S::zero();
        unrolled_for!(i in 0..D => {
            let mut row = [S::zero(); D];
            row[i] = S::one();
            for (xk, &lik) in x[..i].iter().zip(&self.l[i][..i]) {
                for (r, &v) in row[..i].iter_mut().zip(xk) {
                    *r -= lik * v;
                }
            }
            sum += dot(&row[..=i], &row[..=i]) * self.inv_d[i];
            x[i] = row;
        });
        if sum > S::zero() && sum.is_finite() {
            S::one() / sum
        } else {
            S::zero()
        }
    }

    /// `A⁻¹ b = X̃ᵀ D⁻¹ X̃ b` with `X̃ = L̃⁻¹` from [`Cholesky::invert_unit`] of this factor: two
    /// triangular products, whose sums are independent of each other, instead of two
    /// substitutions, each step of which waits for the one before.
    pub fn solve_by_inverse(&self, inverse: &UnitInverse<S, D>, b: &SVector<S, D>) -> SVector<S, D> {
        let x = &inverse.rows;
        let mut y = [S::zero(); D];
        unrolled_for!(i in 0..D => {
            y[i] = dot(&x[i][..=i], &b.as_slice()[..=i]) * self.inv_d[i];
        });
        let mut out = [S::zero(); D];
        unrolled_for!(i in 0..D => {
            for (o, &xic) in out[..=i].iter_mut().zip(&x[i][..=i]) {
                *o += xic * y[i];
            }
        });
        out.into()
    }

    /// A cheaper, looser lower bound of the smallest eigenvalue than
    /// [`Cholesky::smallest_eigenvalue_bound`] (never above it): `1 / Σ_i u_i² / d_i` with
    /// `u_i = 1 + Σ_{k<i} |L̃_ik| u_k`, the triangle inequality's bound on the 1-norm of row i of
    /// `L̃⁻¹` (`D²/2` multiply-adds instead of `D³/6`). A damping that is zero above a threshold
    /// need not compute the tighter bound when this one is above the threshold already.
    pub fn smallest_eigenvalue_quick_bound(&self) -> S {
        let mut u = [S::zero(); D];
        let mut sum = S::zero();
        unrolled_for!(i in 0..D => {
            let row = self.l[i][..i].iter().zip(&u[..i]);
            let ui = S::one() + row.fold(S::zero(), |acc, (&lik, &uk)| acc + lik.abs() * uk);
            u[i] = ui;
            sum += ui * ui * self.inv_d[i];
        });
        if sum > S::zero() && sum.is_finite() {
            S::one() / sum
        } else {
            S::zero()
        }
    }

    /// `A⁻¹`, for the places that need the matrix itself (Λ = (J M⁻¹ Jᵀ)⁻¹).
    pub fn inverse(&self) -> SMatrix<S, D, D> {
        self.solve_matrix(&SMatrix::<S, D, D>::identity())
    }
}

/// `m v` for fixed sizes, column by column (`Σ_c v_c · column c`): each column is contiguous, so the
/// sums run over several rows at once; nalgebra's general product is not inlined here.
#[inline(always)]
pub fn mul_vec<S: RealField + Copy, const R: usize, const C: usize>(
    m: &SMatrix<S, R, C>,
    v: &SVector<S, C>,
) -> SVector<S, R> {
    let mut out = [S::zero(); R];
    for (col, &vc) in m.column_iter().zip(v.iter()) {
        for (o, &mrc) in out.iter_mut().zip(col.iter()) {
            *o += mrc * vc;
        }
    }
    out.into()
}

/// `mᵀ v` for fixed sizes: one dot product per (contiguous) column.
#[inline(always)]
pub fn tr_mul_vec<S: RealField + Copy, const R: usize, const C: usize>(
    m: &SMatrix<S, R, C>,
    v: &SVector<S, R>,
) -> SVector<S, C> {
    let mut out = [S::zero(); C];
    for (o, col) in out.iter_mut().zip(m.column_iter()) {
        *o = col.iter().zip(v.iter()).fold(S::zero(), |acc, (&a, &b)| acc + a * b);
    }
    out.into()
}

/// `true` when every entry off the diagonal is exactly zero (a NaN or an infinity there is not).
/// Branch-free: the magnitudes off the diagonal summed (in one partial sum per row, so that a
/// column's rows share vector registers) and one compare; a sum of magnitudes is 0 only when each
/// is.
#[inline]
pub fn is_diagonal<S: RealField + Copy, const D: usize>(m: &SMatrix<S, D, D>) -> bool {
    let mut acc = [S::zero(); D];
    for c in 0..D {
        for (r, a) in acc.iter_mut().enumerate() {
            if r != c {
                *a += m[(r, c)].abs();
            }
        }
    }
    acc.iter().fold(S::zero(), |s, &a| s + a) == S::zero()
}

/// `m v`, entry by entry when `diagonal` says that `m` has nothing off its diagonal (found by
/// [`is_diagonal`]): the same numbers as [`mul_vec`], whose products with the zeros add nothing.
#[inline(always)]
pub fn mul_vec_diagonal_if<S: RealField + Copy, const D: usize>(
    m: &SMatrix<S, D, D>,
    v: &SVector<S, D>,
    diagonal: bool,
) -> SVector<S, D> {
    if diagonal {
        SVector::<S, D>::from_fn(|r, _| m[(r, r)] * v[r])
    } else {
        mul_vec(m, v)
    }
}

/// `true` when every element is finite.
#[inline]
pub fn all_finite<S: RealField + Copy, const R: usize, const C: usize>(m: &SMatrix<S, R, C>) -> bool {
    non_finite_sum(m) == S::zero()
}

/// `Σ (x − x)` over the elements: `x − x` is 0 for a finite x and NaN for an infinite or NaN one,
/// and a NaN survives any sum, so the sum is 0 exactly when every element is finite. Branch-free
/// (a test per element would be a compare and a branch each), in two independent partial sums (a
/// vector register's two lanes).
#[inline]
pub fn non_finite_sum<S: RealField + Copy, const R: usize, const C: usize>(m: &SMatrix<S, R, C>) -> S {
    let mut acc = [S::zero(); 2];
    for (k, &x) in m.as_slice().iter().enumerate() {
        // `x − x` on purpose: 0 or NaN, the test itself.
        #[allow(clippy::eq_op)]
        let zero_if_finite = x - x;
        acc[k % 2] += zero_if_finite;
    }
    acc[0] + acc[1]
}

/// Eigen-decomposition of a symmetric matrix by cyclic Jacobi rotations: `(values, vectors)` with
/// `A = V diag(values) Vᵀ`, eigenvector `k` in column `k`, values ascending. Off the cyclic path
/// (the gain check); converges quadratically, at most `sweeps` sweeps (10 are plenty for D ≤ 12).
pub fn symmetric_eigen<S: RealField + Copy, const D: usize>(
    a: &SMatrix<S, D, D>,
    sweeps: usize,
) -> (SVector<S, D>, SMatrix<S, D, D>) {
    let mut a = (a + a.transpose()) * nalgebra::convert::<f64, S>(0.5);
    let mut v = SMatrix::<S, D, D>::identity();
    let two: S = nalgebra::convert(2.0);
    for _ in 0..sweeps {
        let mut off = S::zero();
        for p in 0..D {
            for q in (p + 1)..D {
                off += a[(p, q)] * a[(p, q)];
            }
        }
        if !(off > S::default_epsilon() * S::default_epsilon() * a.norm_squared()) {
            break;
        }
        for p in 0..D {
            for q in (p + 1)..D {
                let apq = a[(p, q)];
                if apq == S::zero() {
                    continue;
                }
                let theta = (a[(q, q)] - a[(p, p)]) / (two * apq);
                let t = theta.signum() / (theta.abs() + (theta * theta + S::one()).sqrt());
                let t = if theta == S::zero() { S::one() } else { t };
                let c = S::one() / (t * t + S::one()).sqrt();
                let s = t * c;
                for k in 0..D {
                    let akp = a[(k, p)];
                    let akq = a[(k, q)];
                    a[(k, p)] = c * akp - s * akq;
                    a[(k, q)] = s * akp + c * akq;
                }
                for k in 0..D {
                    let apk = a[(p, k)];
                    let aqk = a[(q, k)];
                    a[(p, k)] = c * apk - s * aqk;
                    a[(q, k)] = s * apk + c * aqk;
                }
                for k in 0..D {
                    let vkp = v[(k, p)];
                    let vkq = v[(k, q)];
                    v[(k, p)] = c * vkp - s * vkq;
                    v[(k, q)] = s * vkp + c * vkq;
                }
            }
        }
    }
    // Selection sort ascending (D is small).
    let mut values = SVector::<S, D>::from_fn(|i, _| a[(i, i)]);
    for i in 0..D {
        let mut m = i;
        for j in (i + 1)..D {
            if values[j] < values[m] {
                m = j;
            }
        }
        if m != i {
            values.swap_rows(i, m);
            v.swap_columns(i, m);
        }
    }
    (values, v)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix3, Vector3};

    #[test]
    fn is_diagonal_looks_at_every_entry_off_the_diagonal_and_nothing_else() {
        let mut m = SMatrix::<f64, 6, 6>::identity() * 80.0;
        m[(3, 3)] = f64::NAN;
        m[(4, 4)] = 0.0;
        assert!(is_diagonal(&m), "the diagonal itself is not tested");
        for (r, c) in (0..6).flat_map(|r| (0..6).map(move |c| (r, c))).filter(|(r, c)| r != c) {
            for x in [1e-300, -1e-300, f64::MIN_POSITIVE / 4.0, 2.0, f64::INFINITY, f64::NEG_INFINITY, f64::NAN] {
                let mut n = m;
                n[(r, c)] = x;
                assert!(!is_diagonal(&n), "{x:e} at ({r}, {c})");
            }
            let mut n = m;
            n[(r, c)] = -0.0;
            assert!(is_diagonal(&n), "-0 at ({r}, {c})");
        }
        // Every entry off the diagonal at f64::MAX: the sum overflows to +inf, not to zero.
        let full = SMatrix::<f64, 7, 7>::from_fn(|r, c| if r == c { 1.0 } else { f64::MAX });
        assert!(!is_diagonal(&full));
    }

    #[test]
    fn solves_a_positive_definite_system() {
        let a = Matrix3::new(4.0, 2.0, 0.6, 2.0, 5.0, 1.0, 0.6, 1.0, 3.0);
        let c = Cholesky::new(&a).unwrap();
        assert!((c.l() * c.l().transpose() - a).norm() < 1e-14);
        let b = Vector3::new(1.0, -2.0, 0.5);
        assert!((a * c.solve(&b) - b).norm() < 1e-14);
        assert!((a * c.inverse() - Matrix3::identity()).norm() < 1e-14);
        assert!(c.min_pivot() > 0.0);
        let (w, _) = symmetric_eigen(&a, 20);
        let bound = c.smallest_eigenvalue_bound();
        assert!(bound <= w[0] && bound >= w[0] / 3.0, "{bound} vs {}", w[0]);
        let mut inv = UnitInverse::zeroed();
        assert_eq!(c.invert_unit(&mut inv), bound);
        assert!((c.solve_by_inverse(&inv, &b) - c.solve(&b)).norm() < 1e-14);
        let quick = c.smallest_eigenvalue_quick_bound();
        assert!(quick > 0.0 && quick <= bound, "{quick} vs {bound}");
        // Exact for a diagonal matrix: both are 1 / trace(A⁻¹).
        let d = Cholesky::new(&Matrix3::from_diagonal(&Vector3::new(2.0, 4.0, 8.0))).unwrap();
        assert_eq!(d.smallest_eigenvalue_quick_bound(), d.smallest_eigenvalue_bound());
        assert_eq!(d.smallest_eigenvalue_bound(), 1.0 / (0.5 + 0.25 + 0.125));
    }

    #[test]
    fn fixed_size_products_are_nalgebras() {
        let m = nalgebra::SMatrix::<f64, 6, 7>::from_fn(|r, c| (r as f64 * 0.7 - c as f64 * 1.3).sin());
        let v = nalgebra::SVector::<f64, 7>::from_fn(|i, _| i as f64 - 2.5);
        let w = nalgebra::SVector::<f64, 6>::from_fn(|i, _| 1.0 / (i as f64 + 1.0));
        assert!((mul_vec(&m, &v) - m * v).norm() < 1e-13);
        assert!((tr_mul_vec(&m, &w) - m.transpose() * w).norm() < 1e-13);
    }

    #[test]
    fn refuses_singular_indefinite_and_nan() {
        let singular = Matrix3::new(1.0, 1.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0, 1.0);
        assert_eq!(Cholesky::new(&singular), Err(NotPositiveDefinite { pivot: 1 }));
        let indefinite = Matrix3::new(1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 1.0);
        assert_eq!(Cholesky::new(&indefinite), Err(NotPositiveDefinite { pivot: 1 }));
        let mut nan = Matrix3::<f64>::identity();
        nan[(2, 1)] = f64::NAN;
        assert_eq!(Cholesky::new(&nan), Err(NotPositiveDefinite { pivot: 2 }));
        let inf = Matrix3::<f64>::identity() * f64::INFINITY;
        assert!(Cholesky::new(&inf).is_err());
    }

    #[test]
    fn jacobi_eigen_decomposes() {
        let a =
            nalgebra::Matrix4::new(4.0, 1.0, -2.0, 2.0, 1.0, 2.0, 0.0, 1.0, -2.0, 0.0, 3.0, -2.0, 2.0, 1.0, -2.0, -1.0);
        let (w, v) = symmetric_eigen(&a, 20);
        assert!((v * nalgebra::Matrix4::from_diagonal(&w) * v.transpose() - a).norm() < 1e-12);
        assert!((v.transpose() * v - nalgebra::Matrix4::identity()).norm() < 1e-12);
        assert!(w[0] <= w[1] && w[1] <= w[2] && w[2] <= w[3]);
        let (w, _) = symmetric_eigen(&nalgebra::Matrix2::new(2.0, 0.0, 0.0, 1.0), 5);
        assert_eq!(w, nalgebra::Vector2::new(1.0, 2.0));
    }

    #[test]
    fn roundoff_level_pivot_is_refused() {
        // Rank-deficient up to roundoff, as M of the co-located shoulder at J2 = 0.
        let a = Matrix3::new(0.638, 0.638 + 1e-16, 0.0, 0.638 + 1e-16, 0.638, 0.0, 0.0, 0.0, 2.0);
        assert!(Cholesky::new(&a).is_err());
        let f32_ok = Matrix3::<f32>::new(2.0, 0.0, 0.0, 0.0, 0.004, 0.0, 0.0, 0.0, 1.0);
        assert!(Cholesky::new(&f32_ok).is_ok());
    }
}
