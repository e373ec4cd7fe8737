//! Test oracles: the Modern Robotics textbook algorithms written out directly on a
//! [`SerialChain`] (`FKinSpace`, `FKinBody`, `JacobianBody`, eq. 3.33's `Σ J_ibᵀ G_i J_ib`, and
//! ch. 8.3's body-frame `InverseDynamics` with `M_{i-1,i}`, `A_i`, `G_i`). They share nothing with
//! the fast space-frame implementation but the `se3` primitives, which have their own tests.

use nalgebra::{Matrix4, SMatrix, SVector, Vector3, Vector6};
use rand::Rng;
use rand_chacha::ChaCha8Rng;

use super::se3::{ad, adjoint, exp_se3, stack, trans_inv, translation};
use super::{Arm, SerialChain};

/// A uniformly random θ within the position limits.
pub fn random_theta<const N: usize>(arm: &Arm<N>, rng: &mut ChaCha8Rng) -> SVector<f64, N> {
    let l = arm.limits();
    SVector::from_fn(|i, _| rng.random_range(l.position_lower[i]..l.position_upper[i]))
}

/// A random vector with entries in ±`scale`.
pub fn random_vector<const N: usize>(rng: &mut ChaCha8Rng, scale: f64) -> SVector<f64, N> {
    SVector::from_fn(|_, _| rng.random_range(-scale..scale))
}

fn product_of_exponentials<const N: usize>(screws: &[Vector6<f64>], theta: &SVector<f64, N>, count: usize) -> Matrix4<f64> {
    (0..count).fold(Matrix4::identity(), |t, i| t * exp_se3(&(screws[i] * theta[i])))
}

/// MR `FKinSpace`: `e^{[S₁]θ₁}⋯e^{[Sₙ]θₙ} M`.
pub fn fkin_space<const N: usize>(chain: &SerialChain, theta: &SVector<f64, N>) -> Matrix4<f64> {
    let s: Vec<_> = chain.joints().iter().map(|j| j.screw_space).collect();
    product_of_exponentials(&s, theta, N) * chain.home()
}

/// MR `FKinBody`: `M e^{[B₁]θ₁}⋯e^{[Bₙ]θₙ}`.
pub fn fkin_body<const N: usize>(chain: &SerialChain, theta: &SVector<f64, N>) -> Matrix4<f64> {
    let b: Vec<_> = chain.joints().iter().map(|j| j.screw_body).collect();
    chain.home() * product_of_exponentials(&b, theta, N)
}

/// The pose of CoM frame {i} at θ: `e^{[S₁]θ₁}⋯e^{[S_i]θ_i} M_i`.
pub fn link_frame<const N: usize>(chain: &SerialChain, theta: &SVector<f64, N>, i: usize) -> Matrix4<f64> {
    let s: Vec<_> = chain.joints().iter().map(|j| j.screw_space).collect();
    product_of_exponentials(&s, theta, i + 1) * chain.joints()[i].com_frame
}

/// MR `JacobianBody` for body screws `blist` of a frame moved by the first `blist.len()` joints;
/// the remaining columns are zero (the `J_ib` of eq. 3.33).
fn jacobian_body_of<const N: usize>(blist: &[Vector6<f64>], theta: &SVector<f64, N>) -> SMatrix<f64, 6, N> {
    let mut jb = SMatrix::<f64, 6, N>::zeros();
    let mut t = Matrix4::identity();
    for i in (0..blist.len()).rev() {
        jb.set_column(i, &(adjoint(&t) * blist[i]));
        t *= exp_se3(&(blist[i] * -theta[i]));
    }
    jb
}

/// MR `JacobianBody` of the tip.
pub fn jacobian_body<const N: usize>(chain: &SerialChain, theta: &SVector<f64, N>) -> SMatrix<f64, 6, N> {
    let b: Vec<_> = chain.joints().iter().map(|j| j.screw_body).collect();
    jacobian_body_of(&b, theta)
}

/// Eq. 3.33: `M = Σ J_ibᵀ G_i J_ib`, J_ib the body Jacobian of CoM frame {i}.
pub fn mass_matrix<const N: usize>(chain: &SerialChain, theta: &SVector<f64, N>) -> SMatrix<f64, N, N> {
    let mut m = SMatrix::<f64, N, N>::zeros();
    for (i, joint) in chain.joints().iter().enumerate() {
        let to_i = adjoint(&trans_inv(&joint.com_frame));
        let blist: Vec<_> = chain.joints()[..=i].iter().map(|j| to_i * j.screw_space).collect();
        let jib = jacobian_body_of(&blist, theta);
        m += jib.transpose() * joint.spatial_inertia * jib;
    }
    m
}

/// `P(θ) = −Σ m_i g·c_i(θ)`, the potential energy of the bodies (eq. 3.20's P).
pub fn potential_energy<const N: usize>(chain: &SerialChain, theta: &SVector<f64, N>, gravity: &Vector3<f64>) -> f64 {
    (0..N).map(|i| -chain.joints()[i].mass() * gravity.dot(&translation(&link_frame(chain, theta, i)))).sum()
}

/// MR ch. 8.3 `InverseDynamics`: body-frame recursive Newton–Euler on `M_{i-1,i}`, `A_i`, `G_i`;
/// `f_tip` is the wrench the tip applies to the environment, in {b}.
pub fn inverse_dynamics<const N: usize>(
    chain: &SerialChain,
    theta: &SVector<f64, N>,
    theta_dot: &SVector<f64, N>,
    theta_ddot: &SVector<f64, N>,
    gravity: &Vector3<f64>,
    f_tip: &Vector6<f64>,
) -> SVector<f64, N> {
    let mlist = chain.link_to_link();
    let alist = chain.screw_axes_com();
    let glist: Vec<_> = chain.joints().iter().map(|j| j.spatial_inertia).collect();
    let mut ad_t = vec![adjoint(&trans_inv(&mlist[N])); N + 1];
    let mut v = vec![Vector6::zeros(); N + 1];
    let mut vd = vec![Vector6::zeros(); N + 1];
    vd[0] = stack(&Vector3::zeros(), &(-gravity));
    for i in 0..N {
        ad_t[i] = adjoint(&(exp_se3(&(alist[i] * -theta[i])) * trans_inv(&mlist[i])));
        v[i + 1] = ad_t[i] * v[i] + alist[i] * theta_dot[i];
        vd[i + 1] = ad_t[i] * vd[i] + alist[i] * theta_ddot[i] + ad(&v[i + 1]) * alist[i] * theta_dot[i];
    }
    let mut f = *f_tip;
    let mut tau = SVector::<f64, N>::zeros();
    for i in (0..N).rev() {
        f = ad_t[i + 1].transpose() * f + glist[i] * vd[i + 1] - ad(&v[i + 1]).transpose() * (glist[i] * v[i + 1]);
        tau[i] = f.dot(&alist[i]);
    }
    tau
}
