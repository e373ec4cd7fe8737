//! Parcel envelopes: the ranges a Monte-Carlo campaign draws its parcels from, and the draw of
//! episode i, which depends on (seed, i) alone.
//!
//! An envelope is a TOML file (the built-ins `thesis` and `warehouse` are in `envelopes/`).
//! Every key is optional; a number is a fixed value, `{ uniform = [min, max] }` a uniform draw,
//! and a belief may be `"world"` (the controller is told the truth). `[base]` is a scenario as
//! `run --scenario` reads it (`[base.scene]`, `[base.controller]`, …) that the draws are
//! applied to; a key left out takes its value from it.

use std::path::Path;

use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::{RngCore, SeedableRng};
use serde::{Deserialize, Serialize};
use serde_json::{Value as Json, json};

use crate::error::InputError;
use crate::criterion::Criterion;
use crate::limits::LimitMode;
use crate::master::Scenario;
use crate::sensors::{SensorNoise, SensorSpec};

/// The built-in envelopes, by name.
pub const BUILT_IN: [(&str, &str); 2] =
    [("thesis", include_str!("../envelopes/thesis.toml")), ("warehouse", include_str!("../envelopes/warehouse.toml"))];

/// How one number is drawn.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Dist {
    Fixed(f64),
    /// Uniform on [min, max).
    Uniform(f64, f64),
    /// A belief equal to the world's value of the same quantity.
    World,
}

impl Dist {
    /// The value for a uniform number `u` in [0, 1); `world` for [`Dist::World`].
    fn at(self, u: f64, world: f64) -> f64 {
        match self {
            Dist::Fixed(v) => v,
            Dist::Uniform(a, b) => a + (b - a) * u,
            Dist::World => world,
        }
    }

    fn bounds(self) -> Option<(f64, f64)> {
        match self {
            Dist::Fixed(v) => Some((v, v)),
            Dist::Uniform(a, b) => Some((a, b)),
            Dist::World => None,
        }
    }

    fn to_json(self) -> Json {
        match self {
            Dist::Fixed(v) => json!(v),
            Dist::Uniform(a, b) => json!({ "uniform": [a, b] }),
            Dist::World => json!("world"),
        }
    }
}

/// Which axes of the parcel have their centre of mass displaced.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ComAxes {
    /// None: the CoM at the box centre.
    None,
    /// One axis, chosen uniformly among x, y, z.
    One,
    /// All three at once.
    All,
}

/// How the trajectory's duration is chosen: the controller's `trajectory.timing` (`fixed`: the
/// drawn `duration_s`, stretched where the limits need it; `fastest`: time-optimal).
pub use controller_fmu::control::TimingMode as Timing;

/// A parcel envelope.
#[derive(Clone, Debug, PartialEq)]
pub struct Envelope {
    pub name: String,
    /// How it was named on the command line (a built-in's name or the file's path).
    pub source: String,
    pub mass_kg: Dist,
    /// Each of the three sides, drawn independently.
    pub side_m: Dist,
    pub com_axes: ComAxes,
    /// The CoM offset along a displaced axis as a fraction of that side.
    pub com_fraction: Dist,
    pub start_x_m: Dist,
    pub start_y_m: Dist,
    /// Parcel yaw on the floor (degrees).
    pub yaw_deg: Dist,
    pub duration_s: Dist,
    pub timing: Timing,
    pub world_mu: Dist,
    pub belief_mu: Dist,
    pub world_mu_t_m: Dist,
    pub belief_mu_t_m: Dist,
    pub sensor_noise: SensorNoise,
    pub limits: LimitMode,
    /// Which verdict is an episode's `success` (the rows record both).
    pub criterion: Criterion,
    /// The scenario the draws are applied to (its TOML table, if the envelope has one).
    pub base_table: Option<toml::Table>,
    pub base: Scenario,
}

const KEYS: [&str; 19] = [
    "name",
    "mass_kg",
    "side_m",
    "com_axes",
    "com_fraction",
    "start_x_m",
    "start_y_m",
    "yaw_deg",
    "duration_s",
    "timing",
    "world_mu",
    "belief_mu",
    "world_mu_t_m",
    "belief_mu_t_m",
    "sensor_noise",
    "limits",
    "criterion",
    "base",
    "description",
];

/// What a bound on a drawn number requires.
#[derive(Clone, Copy)]
enum Domain {
    Positive,
    NonNegative,
    Finite,
    /// Inside [−½, ½] (a CoM fraction of the side: inside the box).
    HalfSide,
}

fn input_error(source: &str, msg: impl std::fmt::Display) -> anyhow::Error {
    InputError(format!("envelope {source}: {msg}")).into()
}

fn number(v: &toml::Value) -> Option<f64> {
    match v {
        toml::Value::Float(f) => Some(*f),
        toml::Value::Integer(i) => Some(*i as f64),
        _ => None,
    }
}

fn parse_dist(source: &str, key: &str, v: &toml::Value, belief: bool, domain: Domain) -> anyhow::Result<Dist> {
    let expected = if belief { "a number, { uniform = [min, max] } or \"world\"" } else { "a number or { uniform = [min, max] }" };
    let dist = match v {
        toml::Value::String(s) if belief && s == "world" => return Ok(Dist::World),
        toml::Value::Table(t) => {
            let mut it = t.iter();
            let (Some((kind, arg)), None) = (it.next(), it.next()) else {
                return Err(input_error(source, format!("`{key}`: a distribution is one key, e.g. {{ uniform = [min, max] }}")));
            };
            if kind != "uniform" {
                return Err(input_error(source, format!("`{key}`: unknown distribution `{kind}` (known: uniform; a plain number is a fixed value)")));
            }
            let pair: Option<Vec<f64>> = arg.as_array().map(|a| a.iter().filter_map(number).collect());
            let (a, b) = match (pair.as_deref(), arg.as_array().map(Vec::len)) {
                (Some(&[a, b]), Some(2)) => (a, b),
                _ => return Err(input_error(source, format!("`{key}`: uniform takes two numbers [min, max], got {arg}"))),
            };
            if !(a.is_finite() && b.is_finite()) {
                return Err(input_error(source, format!("`{key}`: uniform bounds must be finite, got [{a}, {b}]")));
            }
            if !(a < b) {
                return Err(input_error(source, format!("`{key}`: empty range uniform [{a}, {b}] (min must be below max; a plain number is a fixed value)")));
            }
            Dist::Uniform(a, b)
        }
        other => match number(other) {
            Some(x) if x.is_finite() => Dist::Fixed(x),
            Some(x) => return Err(input_error(source, format!("`{key}`: must be finite, got {x}"))),
            None => return Err(input_error(source, format!("`{key}`: expected {expected}, got {other}"))),
        },
    };
    let (lo, hi) = dist.bounds().expect("a number or a range");
    let ok = match domain {
        Domain::Positive => lo > 0.0,
        Domain::NonNegative => lo >= 0.0,
        Domain::Finite => true,
        Domain::HalfSide => lo >= -0.5 && hi <= 0.5,
    };
    if !ok {
        let need = match domain {
            Domain::Positive => "positive",
            Domain::NonNegative => "non-negative",
            Domain::Finite => "finite",
            Domain::HalfSide => "inside [-0.5, 0.5] (the CoM inside the box)",
        };
        return Err(input_error(source, format!("`{key}`: every value must be {need}, got {}", dist.to_json())));
    }
    Ok(dist)
}

fn parse_word<T: for<'de> Deserialize<'de>>(source: &str, key: &str, v: &toml::Value, words: &str) -> anyhow::Result<T> {
    v.clone().try_into().map_err(|_| input_error(source, format!("`{key}`: expected one of {words}, got {v}")))
}

impl Envelope {
    /// A built-in envelope by name, or an envelope file.
    ///
    /// # Errors
    /// [`InputError`] naming the file and the key: an unreadable file, bad TOML, an unknown
    /// key, an unknown distribution, an empty range, a value outside its domain.
    pub fn load(name_or_path: &str) -> anyhow::Result<Envelope> {
        if let Some((name, text)) = BUILT_IN.iter().find(|(n, _)| *n == name_or_path) {
            return Envelope::parse(text, name);
        }
        let path = Path::new(name_or_path);
        if !path.is_file() {
            let names: Vec<&str> = BUILT_IN.iter().map(|(n, _)| *n).collect();
            return Err(InputError(format!("--envelope {name_or_path}: neither a built-in envelope ({}) nor a file", names.join(", "))).into());
        }
        let text = std::fs::read_to_string(path).map_err(|e| InputError(format!("cannot read envelope {name_or_path}: {e}")))?;
        Envelope::parse(&text, name_or_path)
    }

    /// Parse envelope TOML; `source` names it in errors.
    ///
    /// # Errors
    /// As [`Envelope::load`].
    pub fn parse(text: &str, source: &str) -> anyhow::Result<Envelope> {
        let table: toml::Table = text.parse().map_err(|e| input_error(source, format!("not valid TOML: {e}")))?;
        for key in table.keys() {
            if !KEYS.contains(&key.as_str()) {
                return Err(input_error(source, format!("unknown key `{key}` (known: {})", KEYS.join(", "))));
            }
        }
        let base_table = match table.get("base") {
            None => None,
            Some(toml::Value::Table(t)) => Some(t.clone()),
            Some(other) => return Err(input_error(source, format!("`base`: expected a table (a scenario), got {other}"))),
        };
        let base: Scenario = match &base_table {
            None => Scenario::default(),
            Some(t) => toml::Value::Table(t.clone()).try_into().map_err(|e| input_error(source, format!("`base`: {e}")))?,
        };
        let s = &base.scene;
        let dist = |key: &str, default: f64, belief: bool, domain: Domain| -> anyhow::Result<Dist> {
            table.get(key).map_or(Ok(Dist::Fixed(default)), |v| parse_dist(source, key, v, belief, domain))
        };
        let word = |key: &str| table.get(key);
        let name = match table.get("name") {
            None => Path::new(source).file_stem().map_or(source.to_string(), |s| s.to_string_lossy().into_owned()),
            Some(toml::Value::String(n)) => n.clone(),
            Some(other) => return Err(input_error(source, format!("`name`: expected a string, got {other}"))),
        };
        Ok(Envelope {
            name,
            source: source.to_string(),
            mass_kg: dist("mass_kg", s.parcel_mass, false, Domain::Positive)?,
            side_m: dist("side_m", s.parcel_size[0], false, Domain::Positive)?,
            com_axes: word("com_axes").map_or(Ok(ComAxes::None), |v| parse_word(source, "com_axes", v, "\"none\", \"one\", \"all\""))?,
            com_fraction: dist("com_fraction", 0.0, false, Domain::HalfSide)?,
            start_x_m: dist("start_x_m", s.parcel_start_xy[0], false, Domain::Finite)?,
            start_y_m: dist("start_y_m", s.parcel_start_xy[1], false, Domain::Finite)?,
            yaw_deg: dist("yaw_deg", 0.0, false, Domain::Finite)?,
            duration_s: dist("duration_s", base.controller.trajectory.duration, false, Domain::Positive)?,
            timing: word("timing").map_or(Ok(Timing::Fixed), |v| parse_word(source, "timing", v, "\"fixed\", \"fastest\""))?,
            world_mu: dist("world_mu", s.mu, false, Domain::Positive)?,
            belief_mu: dist("belief_mu", base.controller.force_closure.mu, true, Domain::Positive)?,
            world_mu_t_m: dist("world_mu_t_m", s.torsional_friction, false, Domain::NonNegative)?,
            belief_mu_t_m: dist("belief_mu_t_m", base.controller.force_closure.mu_torsion, true, Domain::NonNegative)?,
            sensor_noise: word("sensor_noise").map_or(Ok(SensorNoise::Off), |v| parse_word(source, "sensor_noise", v, "\"off\", \"nominal\""))?,
            limits: word("limits").map_or(Ok(LimitMode::Enforce), |v| parse_word(source, "limits", v, "\"enforce\", \"report\""))?,
            criterion: word("criterion").map_or(Ok(Criterion::Cell), |v| parse_word(source, "criterion", v, "\"cell\", \"thesis\""))?,
            base_table,
            base,
        })
    }

    /// The envelope with every default filled in, as JSON (for `summary.json`).
    pub fn resolved(&self) -> Json {
        let mut j = json!({
            "name": self.name,
            "source": self.source,
            "mass_kg": self.mass_kg.to_json(),
            "side_m": self.side_m.to_json(),
            "com_axes": self.com_axes,
            "com_fraction": self.com_fraction.to_json(),
            "start_x_m": self.start_x_m.to_json(),
            "start_y_m": self.start_y_m.to_json(),
            "yaw_deg": self.yaw_deg.to_json(),
            "duration_s": self.duration_s.to_json(),
            "timing": self.timing,
            "world_mu": self.world_mu.to_json(),
            "belief_mu": self.belief_mu.to_json(),
            "world_mu_t_m": self.world_mu_t_m.to_json(),
            "belief_mu_t_m": self.belief_mu_t_m.to_json(),
            "sensor_noise": self.sensor_noise,
            "limits": self.limits,
            "criterion": self.criterion,
        });
        if let Some(t) = &self.base_table {
            j["base"] = serde_json::to_value(t).unwrap_or(Json::Null);
        }
        j
    }

    /// Episode `index`'s parameters: a function of (`seed`, `index`) alone, drawn from the
    /// ChaCha8 stream `index` of the generator seeded with `seed`, one number per field in a
    /// fixed order whether the field is drawn or fixed.
    pub fn draw(&self, seed: u64, index: u64) -> Draw {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(index);
        let mut u = || unit(rng.next_u64());
        let mass_kg = self.mass_kg.at(u(), f64::NAN);
        let size_m = [self.side_m.at(u(), f64::NAN), self.side_m.at(u(), f64::NAN), self.side_m.at(u(), f64::NAN)];
        let axis = ((u() * 3.0) as usize).min(2);
        let fraction = [u(), u(), u()].map(|x| self.com_fraction.at(x, f64::NAN));
        let com_m = std::array::from_fn(|k| {
            let displaced = match self.com_axes {
                ComAxes::None => false,
                ComAxes::One => k == axis,
                ComAxes::All => true,
            };
            if displaced { fraction[k] * size_m[k] } else { 0.0 }
        });
        let start_xy_m = [self.start_x_m.at(u(), f64::NAN), self.start_y_m.at(u(), f64::NAN)];
        let yaw_rad = self.yaw_deg.at(u(), f64::NAN).to_radians();
        let duration_s = self.duration_s.at(u(), f64::NAN);
        let world_mu = self.world_mu.at(u(), f64::NAN);
        let belief_mu = self.belief_mu.at(u(), world_mu);
        let world_mu_t_m = self.world_mu_t_m.at(u(), f64::NAN);
        let belief_mu_t_m = self.belief_mu_t_m.at(u(), world_mu_t_m);
        // 63 bits, so that it is a non-negative int64 in Parquet.
        let noise_seed = rng.next_u64() >> 1;
        Draw {
            mass_kg,
            size_m,
            com_m,
            start_xy_m,
            yaw_rad,
            duration_s,
            timing: self.timing,
            world_mu,
            belief_mu,
            world_mu_t_m,
            belief_mu_t_m,
            sensor_noise: self.sensor_noise,
            noise_seed,
            limits: self.limits,
        }
    }

    /// Every episode on physics profile `physics` (`campaign --physics`), recorded in the
    /// resolved envelope as `[base.scene] physics` (summary.json), as a file would set it.
    pub fn set_physics(&mut self, physics: plant_api::Physics) {
        self.base.scene.physics = physics;
        let base = self.base_table.get_or_insert_with(toml::Table::new);
        let scene = base.entry("scene").or_insert_with(|| toml::Value::Table(toml::Table::new()));
        if let toml::Value::Table(t) = scene {
            t.insert("physics".into(), toml::Value::String(physics.name().into()));
        }
    }

    /// The scenario of a draw: the base with the draw's world in `[scene]`, its beliefs in the
    /// controller, its limit mode and its sensors (seeded with the draw's noise seed).
    pub fn scenario(&self, d: &Draw) -> Scenario {
        let mut sc = self.base.clone();
        let s = &mut sc.scene;
        s.parcel_mass = d.mass_kg;
        s.parcel_size = d.size_m;
        s.parcel_com_offset = d.com_m;
        s.parcel_start_xy = d.start_xy_m;
        s.parcel_yaw = d.yaw_rad;
        s.mu = d.world_mu;
        s.torsional_friction = d.world_mu_t_m;
        sc.controller.trajectory.duration = d.duration_s;
        sc.controller.trajectory.timing = d.timing;
        sc.controller.force_closure.mu = d.belief_mu;
        sc.controller.force_closure.mu_torsion = d.belief_mu_t_m;
        sc.limits = d.limits;
        sc.sensors = SensorSpec::named(d.sensor_noise, d.noise_seed);
        // A cell's controller is tuned for its camera.
        sc.controller.perception = d.sensor_noise.perception();
        sc.criterion = self.criterion;
        sc.consistent()
    }
}

/// A uniform number in [0, 1) from the top 53 bits.
fn unit(bits: u64) -> f64 {
    (bits >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

/// One episode's drawn parameters, world and belief.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Draw {
    pub mass_kg: f64,
    pub size_m: [f64; 3],
    pub com_m: [f64; 3],
    pub start_xy_m: [f64; 2],
    pub yaw_rad: f64,
    pub duration_s: f64,
    pub timing: Timing,
    pub world_mu: f64,
    pub belief_mu: f64,
    pub world_mu_t_m: f64,
    pub belief_mu_t_m: f64,
    pub sensor_noise: SensorNoise,
    pub noise_seed: u64,
    pub limits: LimitMode,
}

#[cfg(test)]
mod tests {
    use super::*;

    fn err(text: &str) -> String {
        format!("{:#}", Envelope::parse(text, "bad.toml").unwrap_err())
    }

    #[test]
    fn the_built_ins_parse_and_draw_inside_their_ranges() {
        let t = Envelope::load("thesis").unwrap();
        let w = Envelope::load("warehouse").unwrap();
        for i in 0..200 {
            let d = t.draw(7, i);
            assert!((1.0..8.0).contains(&d.mass_kg) && (2.0..4.0).contains(&d.duration_s));
            assert!(d.size_m.iter().all(|s| (0.2..0.4).contains(s)));
            assert!(d.com_m.iter().filter(|c| **c != 0.0).count() <= 1, "{d:?}");
            assert!(d.com_m.iter().zip(d.size_m).all(|(c, s)| c.abs() <= 0.25 * s));
            assert_eq!((d.start_xy_m[1], d.world_mu, d.belief_mu), (-0.4, 0.8, 0.8));
            let d = w.draw(7, i);
            assert!((0.5..12.0).contains(&d.mass_kg) && (0.5..1.0).contains(&d.world_mu) && d.belief_mu == 0.8);
            assert!((-0.45..-0.35).contains(&d.start_xy_m[1]) && d.yaw_rad.abs() <= 10f64.to_radians());
            assert!((0.005..0.02).contains(&d.world_mu_t_m) && d.belief_mu_t_m == 0.02);
            let sc = w.scenario(&d);
            // The world in the scene, the belief in the controller.
            assert_eq!((sc.scene.mu, sc.controller.force_closure.mu), (d.world_mu, 0.8));
            assert_eq!((sc.scene.torsional_friction, sc.controller.force_closure.mu_torsion), (d.world_mu_t_m, 0.02));
            assert_eq!(sc.controller.parcel_size, d.size_m);
        }
        // All three CoM axes displaced at once in the warehouse, one of them in the thesis.
        assert!(w.draw(1, 0).com_m.iter().all(|c| *c != 0.0));
        let axes: std::collections::BTreeSet<usize> = (0..60).map(|i| t.draw(1, i).com_m.iter().position(|c| *c != 0.0).unwrap()).collect();
        assert_eq!(axes.len(), 3);
    }

    #[test]
    fn a_draw_depends_on_seed_and_index_alone() {
        let w = Envelope::load("warehouse").unwrap();
        assert_eq!(w.draw(3, 17), w.draw(3, 17));
        assert_ne!(w.draw(3, 17), w.draw(3, 18));
        assert_ne!(w.draw(3, 17), w.draw(4, 17));
    }

    #[test]
    fn bad_envelopes_name_the_key() {
        assert!(err("mass_kg = { gaussian = [1, 2] }").contains("`mass_kg`: unknown distribution `gaussian`"));
        assert!(err("side_m = { uniform = [0.4, 0.2] }").contains("`side_m`: empty range uniform [0.4, 0.2]"));
        assert!(err("world_mu = { uniform = [0.5, 0.5] }").contains("`world_mu`: empty range"));
        assert!(err("mass = 3").contains("unknown key `mass`"));
        assert!(err("mass_kg = { uniform = [-1, 2] }").contains("`mass_kg`: every value must be positive"));
        assert!(err("com_fraction = { uniform = [-0.6, 0.1] }").contains("`com_fraction`"));
        assert!(err("timing = \"slow\"").contains("`timing`: expected one of \"fixed\", \"fastest\""));
        assert!(err("mass_kg = \"world\"").contains("`mass_kg`: expected a number or { uniform"));
        assert!(err("mass_kg = { uniform = [1] }").contains("`mass_kg`: uniform takes two numbers"));
        assert!(err("[base.scene]\nparcel_mas = 3").contains("`base`"));
        assert!(err("mass_kg = [").contains("not valid TOML"));
        assert!(format!("{:#}", Envelope::load("no/such/file.toml").unwrap_err()).contains("neither a built-in envelope"));
    }

    #[test]
    fn a_belief_can_follow_the_world_and_missing_keys_come_from_the_base() {
        let e = Envelope::parse("world_mu = { uniform = [0.5, 1.0] }\nbelief_mu = \"world\"\n[base.scene]\nparcel_mass = 3.0", "x.toml").unwrap();
        let d = e.draw(1, 2);
        assert_eq!(d.belief_mu, d.world_mu);
        assert_eq!(d.mass_kg, 3.0);
        assert_eq!(e.name, "x");
        // The draw's limit mode and sensors reach the scenario; the beliefs are kept.
        let sc = e.scenario(&d);
        assert_eq!(sc.limits, LimitMode::Enforce);
        assert!(sc.sensors.is_off());
        assert_eq!(sc.controller.force_closure.mu, d.world_mu);
        let w = Envelope::load("warehouse").unwrap();
        let (dw, sw) = { let d = w.draw(1, 2); (d, w.scenario(&d)) };
        assert_eq!(sw.sensors, SensorSpec::named(SensorNoise::Nominal, dw.noise_seed));
        assert_eq!(sw.controller.force_closure.mu, 0.8);
        assert_eq!(sw.scene.mu, dw.world_mu);
        assert_eq!(sw.scene.parcel_yaw, dw.yaw_rad);
        assert!(dw.yaw_rad != 0.0 && dw.yaw_rad.abs() <= 10f64.to_radians());
    }
}
