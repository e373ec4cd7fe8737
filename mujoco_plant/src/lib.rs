//! MuJoCo plant.
#[cfg(test)]
mod smoke {
    #[test]
    fn loads_a_model() {
        let m = mujoco_rs::prelude::MjModel::from_xml_string("<mujoco><worldbody><body><freejoint/><geom size='0.1'/></body></worldbody></mujoco>").unwrap();
        assert_eq!(m.ffi().nq, 7);
    }
}
