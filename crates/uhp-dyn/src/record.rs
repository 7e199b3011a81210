//! Field tables of `#[repr(C)]` records: the one description of a record's
//! layout (name, byte offset, element type, count, unit) that its mirrors
//! (numpy dtypes, the MCAP schema, the daemon's layout listing) are derived
//! from and the hand-written ones (ctypes, docs tables) are checked against.
//!
//! [`layout_record!`](crate::layout_record) declares the struct and its table
//! together, so that a field cannot be added to one and not the other.

/// Element type of a record field.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Elem {
    F64,
    U64,
    U32,
    I32,
}

impl Elem {
    /// Bytes of one element.
    pub const fn size(self) -> usize {
        match self {
            Elem::F64 | Elem::U64 => 8,
            Elem::U32 | Elem::I32 => 4,
        }
    }
    /// The ros2msg / numpy-style name: `float64`, `uint64`, `uint32`, `int32`.
    pub const fn c_name(self) -> &'static str {
        match self {
            Elem::F64 => "float64",
            Elem::U64 => "uint64",
            Elem::U32 => "uint32",
            Elem::I32 => "int32",
        }
    }
    /// The Rust name: `f64`, `u64`, `u32`, `i32`.
    pub const fn rust_name(self) -> &'static str {
        match self {
            Elem::F64 => "f64",
            Elem::U64 => "u64",
            Elem::U32 => "u32",
            Elem::I32 => "i32",
        }
    }
}

/// One field of a record.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Field {
    pub name: &'static str,
    /// Byte offset in the record.
    pub offset: usize,
    pub elem: Elem,
    /// Element count, 1 for a scalar.
    pub count: usize,
    /// SI unit, empty for counters, bit sets and unit vectors.
    pub unit: &'static str,
}

impl Field {
    /// Bytes of the field.
    pub const fn size(&self) -> usize {
        self.elem.size() * self.count
    }
}

/// A field's value, borrowed from the record.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Value<'a> {
    F64(&'a [f64]),
    U64(&'a [u64]),
    U32(&'a [u32]),
    I32(&'a [i32]),
}

/// A field's value, borrowed mutably from the record.
#[derive(Debug, PartialEq)]
pub enum ValueMut<'a> {
    F64(&'a mut [f64]),
    U64(&'a mut [u64]),
    U32(&'a mut [u32]),
    I32(&'a mut [i32]),
}

/// A type a record field may have: a scalar element or an array of them.
pub trait FieldType {
    const ELEM: Elem;
    const COUNT: usize;
    fn value(&self) -> Value<'_>;
    fn value_mut(&mut self) -> ValueMut<'_>;
}

macro_rules! scalar_field {
    ($t:ty, $e:ident) => {
        impl FieldType for $t {
            const ELEM: Elem = Elem::$e;
            const COUNT: usize = 1;
            fn value(&self) -> Value<'_> {
                Value::$e(core::slice::from_ref(self))
            }
            fn value_mut(&mut self) -> ValueMut<'_> {
                ValueMut::$e(core::slice::from_mut(self))
            }
        }
        impl<const N: usize> FieldType for [$t; N] {
            const ELEM: Elem = Elem::$e;
            const COUNT: usize = N;
            fn value(&self) -> Value<'_> {
                Value::$e(self)
            }
            fn value_mut(&mut self) -> ValueMut<'_> {
                ValueMut::$e(self)
            }
        }
    };
}
scalar_field!(f64, F64);
scalar_field!(u64, U64);
scalar_field!(u32, U32);
scalar_field!(i32, I32);

/// Whether a table describes its record completely: fields in memory order,
/// no gap, no overlap, ending at `size`. Used in a const assertion by
/// [`layout_record!`](crate::layout_record).
pub const fn is_dense(fields: &[Field], size: usize) -> bool {
    let mut end = 0;
    let mut i = 0;
    while i < fields.len() {
        if fields[i].offset != end {
            return false;
        }
        end += fields[i].size();
        i += 1;
    }
    end == size
}

/// Declares a `#[repr(C)]` struct with public fields and, from the same
/// list, its field table `FIELDS` (name, `offset_of!`, element type, count,
/// unit) and the accessors `values()` / `values_mut()` (the fields in
/// order, no allocation). Each field is `name: type => "unit"`; a record
/// with padding is a compile error.
///
/// ```
/// uhp_dyn::layout_record! {
///     /// A point in time and space.
///     #[derive(Clone, Copy, Debug, Default)]
///     pub struct Point {
///         /// Time (s).
///         pub t: f64 => "s",
///         pub x: [f64; 3] => "m",
///     }
/// }
/// assert_eq!(Point::FIELDS[1].offset, 8);
/// assert_eq!(Point::FIELDS[1].count, 3);
/// ```
#[macro_export]
macro_rules! layout_record {
    (
        $(#[$meta:meta])*
        pub struct $name:ident {
            $( $(#[$fmeta:meta])* pub $field:ident : $ty:ty => $unit:literal ),* $(,)?
        }
    ) => {
        $(#[$meta])*
        #[repr(C)]
        pub struct $name {
            $( $(#[$fmeta])* pub $field: $ty, )*
        }

        impl $name {
            /// Number of fields.
            pub const N_FIELDS: usize = [$(stringify!($field)),*].len();
            /// The record's fields in memory order.
            pub const FIELDS: [$crate::record::Field; $name::N_FIELDS] = [$(
                $crate::record::Field {
                    name: stringify!($field),
                    offset: ::core::mem::offset_of!($name, $field),
                    elem: <$ty as $crate::record::FieldType>::ELEM,
                    count: <$ty as $crate::record::FieldType>::COUNT,
                    unit: $unit,
                }
            ),*];
            /// Every field's value, in the order of [`Self::FIELDS`].
            pub fn values(&self) -> [$crate::record::Value<'_>; $name::N_FIELDS] {
                [$($crate::record::FieldType::value(&self.$field)),*]
            }
            /// Every field's value, mutable, in the order of [`Self::FIELDS`].
            pub fn values_mut(&mut self) -> [$crate::record::ValueMut<'_>; $name::N_FIELDS] {
                [$($crate::record::FieldType::value_mut(&mut self.$field)),*]
            }
        }

        const _: () = assert!(
            $crate::record::is_dense(&$name::FIELDS, ::core::mem::size_of::<$name>()),
            "the record has padding"
        );
    };
}

#[cfg(test)]
mod tests {
    use super::*;

    crate::layout_record! {
        #[derive(Clone, Copy, Debug, Default, PartialEq)]
        pub struct Probe {
            pub a: u32 => "",
            pub b: i32 => "",
            pub c: [f64; 2] => "m",
            pub d: u64 => "ns",
        }
    }

    #[test]
    fn the_table_is_the_struct() {
        let f = Probe::FIELDS;
        assert_eq!(f.map(|f| f.name), ["a", "b", "c", "d"]);
        assert_eq!(f.map(|f| f.offset), [0, 4, 8, 24]);
        assert_eq!(
            f.map(|f| f.elem),
            [Elem::U32, Elem::I32, Elem::F64, Elem::U64]
        );
        assert_eq!(f.map(|f| f.count), [1, 1, 2, 1]);
        assert_eq!(f[2].unit, "m");
        let mut p = Probe::default();
        if let ValueMut::F64(c) = &mut p.values_mut()[2] {
            c[1] = 2.5;
        }
        assert_eq!(p.values()[2], Value::F64(&[0.0, 2.5]));
    }

    #[test]
    fn a_gap_or_a_short_table_is_not_dense() {
        let f = Probe::FIELDS;
        assert!(is_dense(&f, 32));
        assert!(!is_dense(&f, 40));
        assert!(!is_dense(&[f[0], f[2]], 24));
    }
}
