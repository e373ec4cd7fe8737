//! `fmi3DoStep`, `fmi3SetFloat64` and `fmi3GetFloat64` (arrays) do not allocate on their success
//! path (counted by the allocator in `support/`).

#[path = "support/counting_alloc.rs"]
mod counting_alloc;

use std::ffi::CString;

use controller_fmu::fmi3::description::value_reference;
use controller_fmu::fmi3::*;
use controller_fmu::ports::{Access, Causality, PORTS};
use counting_alloc::allocations;
use fmi3Status::{fmi3Error, fmi3OK};

#[test]
fn stepping_the_fmi3_fmu_does_not_allocate() {
    let token = CString::new(instantiation_token()).unwrap();
    // SAFETY: a valid token; no resources (the embedded URDF), no logger.
    let c = unsafe {
        fmi3InstantiateCoSimulation(c"c".as_ptr(), token.as_ptr(), std::ptr::null(), 0, 0, 0, 0, std::ptr::null(), 0, std::ptr::null_mut(), None, None)
    };
    assert!(!c.is_null());
    let inputs = [value_reference("arm1.q").unwrap(), value_reference("arm2.q").unwrap()];
    let values = [0.0, 0.6, 0.0, -1.2, 0.0, 0.8, 0.0, 0.0, 0.6, 0.0, -1.2, 0.0, 0.8, 0.0];
    let outputs: Vec<u32> = PORTS
        .iter()
        .filter(|p| p.causality == Causality::Output && matches!(p.access, Access::Real { .. }))
        .map(|p| value_reference(p.name).unwrap())
        .collect();
    let n: usize = PORTS.iter().filter(|p| p.causality == Causality::Output && matches!(p.access, Access::Real { .. })).map(|p| p.shape.count()).sum();
    let mut out = vec![0.0; n];
    let h = 1.0 / 240.0;
    let mut flags = [0u8; 3];
    let mut last = 0.0;
    // SAFETY: our instance; arrays of the given lengths; writable out-values.
    unsafe {
        assert_eq!(fmi3EnterInitializationMode(c, 0, 0.0, 0.0, 0, 0.0), fmi3OK);
        assert_eq!(fmi3ExitInitializationMode(c), fmi3OK);
        let [a, b, d] = &mut flags;
        let mut step = |k: usize| {
            assert_eq!(fmi3SetFloat64(c, inputs.as_ptr(), inputs.len(), values.as_ptr(), values.len()), fmi3OK);
            assert_eq!(fmi3DoStep(c, k as f64 * h, h, 1, a, b, d, &mut last), fmi3OK);
            assert_eq!(fmi3GetFloat64(c, outputs.as_ptr(), outputs.len(), out.as_mut_ptr(), out.len()), fmi3OK);
        };
        step(0); // first calls: lazily built tables
        step(1);
        let before = allocations();
        for k in 2..1200 {
            step(k);
        }
        assert_eq!(allocations() - before, 0);
        // The counter sees the error path's formatting.
        let before = allocations();
        assert_eq!(fmi3DoStep(c, 0.0, h, 1, std::ptr::null_mut(), std::ptr::null_mut(), std::ptr::null_mut(), std::ptr::null_mut()), fmi3Error);
        assert!(allocations() > before);
        fmi3FreeInstance(c);
    }
}
