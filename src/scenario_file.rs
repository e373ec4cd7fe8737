//! A scenario file (TOML) and the keys it sets explicitly. The file's `[controller]` table holds
//! the controller's beliefs, which are kept as written; the keys that are geometry of the cell
//! (pick, place, the parcel's yaw, fingertip radius, base spacing, gravity) have their source in `[scene]` (and
//! `place_xy`), so a `[controller]` value that disagrees with its source is refused, naming both.

use crate::master::Scenario;

/// A `[controller]` key that is derived from the cell, and the key it is derived from.
const DERIVED: [(&str, &str); 6] = [
    ("controller.fingertip_radius", "scene.fingertip_radius"),
    ("controller.base_half_spacing", "scene.base_half_spacing"),
    ("controller.gravity", "scene.gravity"),
    ("controller.trajectory.pick", "scene.parcel_start_xy (and the believed parcel size: it rests on the floor)"),
    ("controller.trajectory.place", "place_xy (and the believed parcel size: it rests on the floor)"),
    ("controller.parcel_yaw", "scene.parcel_yaw"),
];

/// A scenario as read, before flags change it and the derived keys are checked.
#[derive(Clone, Debug)]
pub struct ScenarioFile {
    pub scenario: Scenario,
    /// The derived `[controller]` keys the file set, with the values it gave.
    given: Vec<(&'static str, Vec<f64>)>,
}

impl Default for ScenarioFile {
    fn default() -> Self {
        Self { scenario: Scenario::default(), given: Vec::new() }
    }
}

fn derived_value(sc: &Scenario, key: &str) -> Vec<f64> {
    let c = &sc.controller;
    match key {
        "controller.fingertip_radius" => vec![c.fingertip_radius],
        "controller.base_half_spacing" => vec![c.base_half_spacing],
        "controller.gravity" => c.gravity.to_vec(),
        "controller.trajectory.pick" => c.trajectory.pick.to_vec(),
        "controller.trajectory.place" => c.trajectory.place.to_vec(),
        "controller.parcel_yaw" => vec![c.parcel_yaw],
        _ => unreachable!("a key of DERIVED"),
    }
}

fn lookup<'a>(table: &'a toml::Table, dotted: &str) -> Option<&'a toml::Value> {
    let mut parts = dotted.split('.');
    let mut value = table.get(parts.next()?)?;
    for p in parts {
        value = value.as_table()?.get(p)?;
    }
    Some(value)
}

fn show(v: &[f64]) -> String {
    if let [x] = v { format!("{x}") } else { format!("{v:?}") }
}

impl ScenarioFile {
    /// Parse a scenario file. An explicit `[controller] parcel_size` is the believed size (as
    /// `parcel_size_belief`; both at once must agree).
    ///
    /// # Errors
    /// A TOML or field error, or `parcel_size_belief` and `controller.parcel_size` disagreeing.
    pub fn parse(text: &str) -> Result<Self, String> {
        let mut scenario: Scenario = toml::from_str(text).map_err(|e| e.to_string())?;
        let table: toml::Table = toml::from_str(text).map_err(|e| e.to_string())?;
        if lookup(&table, "controller.parcel_size").is_some() {
            let size = scenario.controller.parcel_size;
            match scenario.parcel_size_belief {
                Some(b) if b != size => {
                    return Err(format!(
                        "controller.parcel_size = {size:?} conflicts with parcel_size_belief = {b:?}: both are the believed parcel size; give one"
                    ));
                }
                _ => scenario.parcel_size_belief = Some(size),
            }
        }
        let given = DERIVED
            .iter()
            .filter(|(key, _)| lookup(&table, key).is_some())
            .map(|&(key, _)| (key, derived_value(&scenario, key)))
            .collect();
        Ok(Self { scenario, given })
    }

    /// The scenario with its derived keys derived ([`Scenario::consistent`]).
    ///
    /// # Errors
    /// A derived `[controller]` key the file set that disagrees with its source, naming both.
    pub fn resolve(self) -> Result<Scenario, String> {
        let sc = self.scenario.consistent();
        for (key, value) in &self.given {
            let derived = derived_value(&sc, key);
            if *value != derived {
                let (_, source) = DERIVED.iter().find(|(k, _)| k == key).expect("listed");
                return Err(format!(
                    "{key} = {} conflicts with {source}, which gives {}: geometry of the cell has one source; leave {key} out",
                    show(value),
                    show(&derived)
                ));
            }
        }
        Ok(sc)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn resolve(text: &str) -> Result<Scenario, String> {
        ScenarioFile::parse(text)?.resolve()
    }

    #[test]
    fn an_empty_file_is_the_default_scenario() {
        assert_eq!(resolve("").unwrap(), Scenario::default());
    }

    #[test]
    fn a_belief_that_differs_from_the_truth_is_kept() {
        let sc = resolve("[scene]\nmu = 1.0\ntorsional_friction = 0.01\n[controller.force_closure]\nmu = 0.6\nmu_torsion = 0.015\n").unwrap();
        assert_eq!((sc.scene.mu, sc.controller.force_closure.mu), (1.0, 0.6));
        assert_eq!((sc.scene.torsional_friction, sc.controller.force_closure.mu_torsion), (0.01, 0.015));
        // Nothing given: the controller believes the nominal values whatever the world is.
        let sc = resolve("[scene]\nmu = 0.5\ntorsional_friction = 0.005\n").unwrap();
        assert_eq!((sc.controller.force_closure.mu, sc.controller.force_closure.mu_torsion), (0.8, 0.02));
    }

    #[test]
    fn the_believed_size_is_the_truth_unless_given() {
        let sc = resolve("[scene]\nparcel_size = [0.3, 0.3, 0.3]\n").unwrap();
        assert_eq!(sc.controller.parcel_size, [0.3; 3]);
        assert_eq!(sc.controller.trajectory.pick, [0.0, -0.4, 0.15]);
        let sc = resolve("[scene]\nparcel_size = [0.3, 0.3, 0.3]\n[controller]\nparcel_size = [0.32, 0.3, 0.3]\n").unwrap();
        assert_eq!((sc.scene.parcel_size, sc.controller.parcel_size), ([0.3; 3], [0.32, 0.3, 0.3]));
        let sc = resolve("parcel_size_belief = [0.25, 0.2, 0.2]\n").unwrap();
        assert_eq!(sc.controller.parcel_size, [0.25, 0.2, 0.2]);
        let err = resolve("parcel_size_belief = [0.25, 0.2, 0.2]\n[controller]\nparcel_size = [0.2, 0.2, 0.2]\n").unwrap_err();
        assert!(err.contains("controller.parcel_size") && err.contains("parcel_size_belief"), "{err}");
    }

    #[test]
    fn geometry_given_twice_must_agree_and_a_conflict_names_both_keys() {
        // Agreeing is fine.
        resolve("[scene]\nfingertip_radius = 0.05\n[controller]\nfingertip_radius = 0.05\n").unwrap();
        resolve("[controller.trajectory]\npick = [0.0, -0.4, 0.1]\n").unwrap();
        let cases = [
            ("[controller]\nfingertip_radius = 0.05\n", "controller.fingertip_radius", "scene.fingertip_radius"),
            ("[scene]\nbase_half_spacing = 0.9\n[controller]\nbase_half_spacing = 0.78\n", "controller.base_half_spacing", "scene.base_half_spacing"),
            ("[controller]\ngravity = [0.0, 0.0, -9.8]\n", "controller.gravity", "scene.gravity"),
            ("[controller.trajectory]\npick = [0.1, -0.4, 0.1]\n", "controller.trajectory.pick", "scene.parcel_start_xy"),
            ("place_xy = [0.1, 0.4]\n[controller.trajectory]\nplace = [0.0, 0.4, 0.1]\n", "controller.trajectory.place", "place_xy"),
            ("[scene]\nparcel_yaw = 0.1\n[controller]\nparcel_yaw = 0.0\n", "controller.parcel_yaw", "scene.parcel_yaw"),
        ];
        for (text, key, source) in cases {
            let err = resolve(text).unwrap_err();
            assert!(err.contains(key) && err.contains(source), "{text}: {err}");
        }
    }

    #[test]
    fn the_limits_and_sensors_are_read_from_the_file() {
        let sc = resolve("limits = \"enforce\"\n[sensors]\nseed = 4\npose_rate_hz = 30.0\n").unwrap();
        assert_eq!(sc.limits, crate::limits::LimitMode::Enforce);
        assert_eq!((sc.sensors.seed, sc.sensors.pose_rate_hz, sc.sensors.position_sigma_m), (4, 30.0, 0.0));
        assert!(ScenarioFile::parse("[sensors]\nrate = 30.0\n").unwrap_err().contains("rate"));
    }

    #[test]
    fn a_flag_after_the_file_can_make_a_conflict() {
        let mut f = ScenarioFile::parse("[controller.trajectory]\npick = [0.0, -0.4, 0.1]\n").unwrap();
        f.scenario.scene.parcel_start_xy[0] = 0.1; // --start-x 0.1
        assert!(f.resolve().unwrap_err().contains("controller.trajectory.pick"));
    }
}
