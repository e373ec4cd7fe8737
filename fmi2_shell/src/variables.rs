//! A port table, generic over the data `D` its ports read and write: a [`Port`] is a typed,
//! possibly vector-valued port; [`flatten`] turns a table into FMI scalar variables
//! `name[1]`…`name[n]` (structured naming, 1-based), numbered in table order, so the value
//! reference of a variable is its position in the flattened list. Each FMU declares its ports
//! once; the model description and the `fmi2Get*`/`fmi2Set*` dispatch are generated from them.

/// FMI 2.0 causality.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Causality {
    Parameter,
    Input,
    Output,
}

impl Causality {
    pub fn as_str(self) -> &'static str {
        match self {
            Causality::Parameter => "parameter",
            Causality::Input => "input",
            Causality::Output => "output",
        }
    }
}

/// FMI 2.0 variability.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Variability {
    /// Set before initialization ends, constant afterwards.
    Fixed,
    /// Changes only at communication points (a sampled system's outputs).
    Discrete,
    /// A physical signal.
    Continuous,
}

impl Variability {
    pub fn as_str(self) -> &'static str {
        match self {
            Variability::Fixed => "fixed",
            Variability::Discrete => "discrete",
            Variability::Continuous => "continuous",
        }
    }
}

/// Scalar or vector port; a vector's elements are named for the description.
#[derive(Clone, Copy, Debug)]
pub enum Shape {
    Scalar,
    Array(&'static [&'static str]),
}

impl Shape {
    /// Number of scalar variables.
    pub fn count(self) -> usize {
        match self {
            Shape::Scalar => 1,
            Shape::Array(e) => e.len(),
        }
    }
}

/// How to read and write one port's element `k` (0-based) in `D`.
pub enum Access<D: 'static> {
    /// A Real; with `place`, [`Variable`] reads and writes it at its offset in `D` instead of
    /// calling `get` or `set`: the per-step copies of the FMI calls are a load or store a number.
    Real { get: fn(&D, usize) -> f64, set: Option<fn(&mut D, usize, f64)>, place: Option<RealPlace<D>> },
    /// An Integer; `set` returns `false` for a value outside `min..=max` (an enum's codes).
    Integer { get: fn(&D, usize) -> i32, set: Option<fn(&mut D, usize, i32) -> bool>, min: i32, max: i32 },
    Boolean { get: fn(&D, usize) -> bool, set: Option<fn(&mut D, usize, bool)> },
}

// Derived Clone/Copy would require `D: Copy`; function pointers are Copy whatever `D` is.
impl<D> Clone for Access<D> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<D> Copy for Access<D> {}

/// Where element `k` of a Real port lives in `d`, for its byte offset in `D`.
pub struct RealPlace<D: 'static>(fn(&D, usize) -> *const f64);

impl<D> Clone for RealPlace<D> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<D> Copy for RealPlace<D> {}

impl<D> RealPlace<D> {
    /// # Safety
    /// `place(d, k)` must point to the element in `d` itself, at the same offset for every
    /// `d`: a path of fields and array elements (`&raw const d.inputs.q[0][k]`), never behind
    /// a pointer or inside an enum's variant, so that the offset holds an initialised `f64` in
    /// any `D`. [`flatten`] checks it on `D::default()` against `get` and `set`.
    pub const unsafe fn new(place: fn(&D, usize) -> *const f64) -> Self {
        Self(place)
    }
}

impl<D> Access<D> {
    /// The FMI type name.
    pub fn type_name(&self) -> &'static str {
        match self {
            Access::Real { .. } => "Real",
            Access::Integer { .. } => "Integer",
            Access::Boolean { .. } => "Boolean",
        }
    }
}

/// One port of an FMU.
pub struct Port<D: 'static> {
    pub name: &'static str,
    pub shape: Shape,
    pub causality: Causality,
    pub variability: Variability,
    /// A unit of the FMU's unit table, or none for a dimensionless (or mixed-unit) value.
    pub unit: Option<&'static str>,
    pub description: &'static str,
    pub access: Access<D>,
}

impl<D> Clone for Port<D> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<D> Copy for Port<D> {}

/// One FMI scalar variable: element `index` of `port`.
pub struct Variable<D: 'static> {
    /// `port.name`, or `port.name[index + 1]` for a vector port.
    pub name: String,
    /// The value reference: the variable's position in the flattened table.
    pub vr: u32,
    pub port: &'static Port<D>,
    pub index: usize,
    /// The port's description, with the element's name for a vector port.
    pub description: String,
    /// A Real's byte offset in `D`, from its [`RealPlace`] (checked by [`flatten`]).
    real_offset: Option<usize>,
}

impl<D> Variable<D> {
    pub fn causality(&self) -> Causality {
        self.port.causality
    }

    /// The value as a Real, if it is one.
    pub fn get_real(&self, d: &D) -> Option<f64> {
        if let Some(offset) = self.real_offset {
            // SAFETY: the offset is from `flatten`.
            return Some(unsafe { read_at(d, offset) });
        }
        match self.port.access {
            Access::Real { get, .. } => Some(get(d, self.index)),
            _ => None,
        }
    }

    pub fn get_integer(&self, d: &D) -> Option<i32> {
        match self.port.access {
            Access::Integer { get, .. } => Some(get(d, self.index)),
            _ => None,
        }
    }

    pub fn get_boolean(&self, d: &D) -> Option<bool> {
        match self.port.access {
            Access::Boolean { get, .. } => Some(get(d, self.index)),
            _ => None,
        }
    }

    /// Write a Real at its place, else through the table's setter; `false` if the variable is
    /// no settable Real.
    /// (This does not check causality: the FMU shell does, before it calls a setter.)
    pub fn set_real(&self, d: &mut D, x: f64) -> bool {
        match (self.port.access, self.real_offset) {
            (Access::Real { set: Some(_), .. }, Some(offset)) => {
                // SAFETY: the offset is from `flatten`; `set` says the element is writable.
                unsafe { write_at(d, offset, x) };
                true
            }
            (Access::Real { set: Some(set), .. }, None) => {
                set(d, self.index, x);
                true
            }
            _ => false,
        }
    }

    /// Write an Integer through the table's setter; `false` if the variable is no settable
    /// Integer or `x` is outside its range.
    pub fn set_integer(&self, d: &mut D, x: i32) -> bool {
        match self.port.access {
            Access::Integer { set: Some(set), .. } => set(d, self.index, x),
            _ => false,
        }
    }
}

impl<D: Default> Variable<D> {
    /// The start value as it appears in the model description (`None` for outputs), read
    /// from `D::default()`.
    pub fn start(&self) -> Option<String> {
        if self.port.causality == Causality::Output {
            return None;
        }
        let d = D::default();
        Some(match self.port.access {
            Access::Real { get, .. } => format!("{:?}", get(&d, self.index)),
            Access::Integer { get, .. } => get(&d, self.index).to_string(),
            Access::Boolean { get, .. } => get(&d, self.index).to_string(),
        })
    }
}

/// The f64 at byte `offset` of `d`.
///
/// # Safety
/// `offset` must be a Real's offset from [`flatten`] (or one it is checking).
unsafe fn read_at<D>(d: &D, offset: usize) -> f64 {
    // SAFETY: an initialised, aligned f64 inside `d` (the caller's contract).
    unsafe { std::ptr::from_ref(d).byte_add(offset).cast::<f64>().read() }
}

/// Writes `x` at byte `offset` of `d`.
///
/// # Safety
/// As [`read_at`].
unsafe fn write_at<D>(d: &mut D, offset: usize, x: f64) {
    // SAFETY: an aligned f64 inside `d` (the caller's contract).
    unsafe { std::ptr::from_mut(d).byte_add(offset).cast::<f64>().write(x) }
}

/// A list of Real variables with places, copied to or from a slice in one pass: a master's
/// per-step copy of its inputs and outputs, without a lookup per number.
pub struct RealSlots<D: 'static> {
    offsets: Vec<usize>,
    writable: bool,
    _data: std::marker::PhantomData<fn(&D)>,
}

impl<D> RealSlots<D> {
    /// The slots of `variables`, in order; `None` if one is no Real with a place.
    pub fn new<'a>(variables: impl IntoIterator<Item = &'a Variable<D>>) -> Option<Self> {
        let (mut offsets, mut writable) = (Vec::new(), true);
        for v in variables {
            offsets.push(v.real_offset?);
            writable &= matches!(v.port.access, Access::Real { set: Some(_), .. });
        }
        Some(Self { offsets, writable, _data: std::marker::PhantomData })
    }

    /// The variables' values in `d`, into `values` (as far as both go).
    pub fn read(&self, d: &D, values: &mut [f64]) {
        for (x, &offset) in values.iter_mut().zip(&self.offsets) {
            // SAFETY: the offsets are from `flatten`.
            *x = unsafe { read_at(d, offset) };
        }
    }

    /// Writes `values` into the variables in `d` (as far as both go); `false` (and nothing
    /// written) if one of them has no setter.
    pub fn write(&self, d: &mut D, values: &[f64]) -> bool {
        if self.writable {
            for (&x, &offset) in values.iter().zip(&self.offsets) {
                // SAFETY: the offsets are from `flatten`, and every variable is writable.
                unsafe { write_at(d, offset, x) };
            }
        }
        self.writable
    }
}

/// The byte offset in `D` of element `k` of a Real port with a [`RealPlace`], checked on
/// `D::default()`: inside `D`, aligned, read by `get` and written by `set`.
///
/// # Panics
/// If the place fails a check (a wrong port table).
fn real_offset<D: Default>(port: &Port<D>, k: usize) -> Option<usize> {
    let Access::Real { get, set, place: Some(RealPlace(place)) } = port.access else { return None };
    let mut d = D::default();
    let offset = place(&d, k).addr().wrapping_sub(std::ptr::from_ref(&d).addr());
    assert!(
        offset.checked_add(size_of::<f64>()).is_some_and(|end| end <= size_of::<D>()) && offset % align_of::<f64>() == 0,
        "{}[{k}]: its place is not an f64 inside the data",
        port.name
    );
    // SAFETY: in bounds and aligned (above); initialised by `RealPlace::new`'s contract.
    let at = |d: &D| unsafe { read_at(d, offset) }.to_bits();
    assert_eq!(at(&d), get(&d, k).to_bits(), "{}[{k}]: its place is not what get reads", port.name);
    if let Some(set) = set {
        let probe = f64::from_bits(0x7ff8_dead_beef_0001);
        set(&mut d, k, probe);
        assert_eq!(at(&d), probe.to_bits(), "{}[{k}]: its place is not what set writes", port.name);
    }
    Some(offset)
}

/// The scalar variables of `ports`, in value-reference order.
///
/// # Panics
/// If the table has 2³² variables or more, or a Real's place is wrong.
pub fn flatten<D: Default>(ports: &'static [Port<D>]) -> Vec<Variable<D>> {
    let mut out = Vec::new();
    for port in ports {
        for index in 0..port.shape.count() {
            let (name, description) = match port.shape {
                Shape::Scalar => (port.name.to_string(), port.description.to_string()),
                Shape::Array(elements) => (format!("{}[{}]", port.name, index + 1), format!("{} [{}]", port.description, elements[index])),
            };
            let vr = u32::try_from(out.len()).expect("fewer than 2^32 variables");
            out.push(Variable { name, vr, port, index, description, real_offset: real_offset(port, index) });
        }
    }
    out
}

/// The first Real input of `variables` that is not finite in `d`, with its value.
pub fn first_non_finite_input<'a, D>(variables: &'a [Variable<D>], d: &D) -> Option<(&'a Variable<D>, f64)> {
    variables.iter().filter(|v| v.causality() == Causality::Input).find_map(|v| {
        let x = v.get_real(d)?;
        (!x.is_finite()).then_some((v, x))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Default)]
    struct Data {
        a: [f64; 2],
        b: f64,
    }

    const fn port(name: &'static str, get: fn(&Data, usize) -> f64, place: fn(&Data, usize) -> *const f64) -> Port<Data> {
        Port {
            name,
            shape: Shape::Array(&["1", "2"]),
            causality: Causality::Input,
            variability: Variability::Continuous,
            unit: None,
            description: "",
            // SAFETY: the places below are fields of `Data` (the wrong one too: flatten refuses it).
            access: Access::Real { get, set: Some(|d, k, x| d.a[k] = x), place: Some(unsafe { RealPlace::new(place) }) },
        }
    }

    static RIGHT: [Port<Data>; 1] = [port("a", |d, k| d.a[k], |d, k| &raw const d.a[k])];
    static WRONG: [Port<Data>; 1] = [port("a", |d, k| d.a[k], |d, _| &raw const d.b)];

    #[test]
    fn a_place_reads_and_writes_the_field_of_its_getter_and_setter() {
        let vs = flatten(&RIGHT);
        let mut d = Data { a: [1.5, 2.5], b: 7.0 };
        assert_eq!(vs.iter().map(|v| v.get_real(&d)).collect::<Vec<_>>(), [Some(1.5), Some(2.5)]);
        assert!(vs[1].set_real(&mut d, -3.0));
        assert_eq!((d.a, d.b), ([1.5, -3.0], 7.0));
        let slots = RealSlots::new(&vs).unwrap();
        assert!(slots.write(&mut d, &[4.0, 5.0]));
        let mut out = [0.0; 2];
        slots.read(&d, &mut out);
        assert_eq!((out, d.a, d.b), ([4.0, 5.0], [4.0, 5.0], 7.0));
    }

    #[test]
    #[should_panic(expected = "a[0]: its place is not what set writes")]
    fn a_place_that_is_not_the_setters_field_is_refused() {
        flatten(&WRONG);
    }
}
