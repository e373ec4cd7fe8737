//! `fmi2DoStep`, `fmi2SetReal` and `fmi2GetReal` do not allocate on their success path
//! (counted by the allocator in `support/`).

#[path = "support/counting_alloc.rs"]
mod counting_alloc;
#[path = "support/fmu.rs"]
mod fmu;

use controller_fmu::fmi2::*;
use counting_alloc::allocations;
use fmu::*;

#[test]
fn stepping_the_fmu_does_not_allocate() {
    let f = instantiate();
    f.initialize();
    let inputs: Vec<_> = ["arm1.q[2]", "arm2.q[2]", "arm1.q[4]", "arm2.q[4]"].map(vr).to_vec();
    let values = [0.6, 0.6, -1.2, -1.2];
    let outputs = real_outputs();
    let mut out = vec![0.0; outputs.len()];
    run(&f, 0, 2); // first calls: lazily built tables
    let before = allocations();
    for k in 2..1200 {
        let t = k as f64 * H;
        // SAFETY: arrays of the given lengths.
        unsafe {
            assert_eq!(fmi2SetReal(f.c, inputs.as_ptr(), inputs.len(), values.as_ptr()), fmi2Status::fmi2OK);
            assert_eq!(fmi2DoStep(f.c, t, H, fmi2True), fmi2Status::fmi2OK);
            assert_eq!(fmi2GetReal(f.c, outputs.as_ptr(), outputs.len(), out.as_mut_ptr()), fmi2Status::fmi2OK);
        }
    }
    assert_eq!(allocations() - before, 0);
    // The counter sees the error path's formatting.
    let before = allocations();
    assert_eq!(f.do_step(0.0, H), fmi2Status::fmi2Error);
    assert!(allocations() > before);
}
