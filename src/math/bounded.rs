//! Boxed slices whose deserialised length is capped: the compact heap parts of a closed
//! loop (a polyline's segments, a disturbance's frequencies and terms) are read from
//! untrusted saved states, so a decoded length never allocates more than its cap.

use serde::de::{Deserialize, Deserializer, Error, SeqAccess, Visitor};

/// Bytes the allocator holds beyond a heap block of a multiple of 8 bytes, at most (glibc
/// malloc: an 8-byte header, chunks rounded up to 16 bytes).
pub const ALLOC_OVERHEAD: usize = 16;

/// Heap bytes of a boxed slice as the allocator holds them, at most: its elements plus
/// [`ALLOC_OVERHEAD`] (0 when empty: an empty box does not allocate).
pub fn heap_bytes<T>(b: &[T]) -> usize {
    match std::mem::size_of_val(b) {
        0 => 0,
        n => n + ALLOC_OVERHEAD,
    }
}

/// Deserialises a sequence of at most `MAX` elements into a boxed slice (an error, with
/// nothing beyond `MAX` elements allocated, when it is longer). For
/// `#[serde(deserialize_with = "crate::math::bounded::boxed_slice::<_, _, MAX>")]`.
pub fn boxed_slice<'de, D, T, const MAX: usize>(d: D) -> Result<Box<[T]>, D::Error>
where
    D: Deserializer<'de>,
    T: Deserialize<'de>,
{
    struct Bounded<T, const MAX: usize>(std::marker::PhantomData<T>);

    impl<'de, T: Deserialize<'de>, const MAX: usize> Visitor<'de> for Bounded<T, MAX> {
        type Value = Box<[T]>;

        fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
            write!(f, "a sequence of at most {MAX} elements")
        }

        fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Self::Value, A::Error> {
            let n = seq.size_hint().unwrap_or(0);
            if n > MAX {
                return Err(A::Error::invalid_length(n, &self));
            }
            let mut v = Vec::with_capacity(n);
            while let Some(x) = seq.next_element()? {
                if v.len() == MAX {
                    return Err(A::Error::invalid_length(MAX + 1, &self));
                }
                v.push(x);
            }
            Ok(v.into_boxed_slice())
        }
    }

    d.deserialize_seq(Bounded::<T, MAX>(std::marker::PhantomData))
}
