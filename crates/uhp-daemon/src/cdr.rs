//! Just enough little-endian CDR (XCDR1, as ROS 2 uses) for the daemon's
//! fixed messages: primitives, fixed arrays and strings. Alignment is relative
//! to the byte after the 4-byte encapsulation header.

/// CDR_LE encapsulation header.
pub const HEADER: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

/// Appends to a reused buffer: no allocation once it has grown.
pub struct Writer<'a> {
    buf: &'a mut Vec<u8>,
}

impl<'a> Writer<'a> {
    pub fn new(buf: &'a mut Vec<u8>) -> Self {
        buf.clear();
        buf.extend_from_slice(&HEADER);
        Writer { buf }
    }
    fn align(&mut self, n: usize) {
        while !(self.buf.len() - 4).is_multiple_of(n) {
            self.buf.push(0);
        }
    }
    pub fn u8(&mut self, v: u8) {
        self.buf.push(v);
    }
    pub fn bool(&mut self, v: bool) {
        self.buf.push(v as u8);
    }
    pub fn u32(&mut self, v: u32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    pub fn i32(&mut self, v: i32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    pub fn u64(&mut self, v: u64) {
        self.align(8);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    pub fn f64(&mut self, v: f64) {
        self.align(8);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    pub fn string(&mut self, s: &str) {
        self.u32(s.len() as u32 + 1);
        self.buf.extend_from_slice(s.as_bytes());
        self.buf.push(0);
    }
}

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum CdrError {
    #[error("CDR message truncated")]
    Truncated,
    #[error("unsupported CDR encapsulation {0:?}")]
    Encapsulation([u8; 2]),
}

pub struct Reader<'a> {
    data: &'a [u8],
    pos: usize,
}

impl<'a> Reader<'a> {
    pub fn new(data: &'a [u8]) -> Result<Self, CdrError> {
        if data.len() < 4 {
            return Err(CdrError::Truncated);
        }
        if data[..2] != HEADER[..2] {
            return Err(CdrError::Encapsulation([data[0], data[1]]));
        }
        Ok(Reader { data, pos: 4 })
    }
    fn align(&mut self, n: usize) {
        while !(self.pos - 4).is_multiple_of(n) {
            self.pos += 1;
        }
    }
    fn take<const N: usize>(&mut self) -> Result<[u8; N], CdrError> {
        let b = self
            .data
            .get(self.pos..self.pos + N)
            .ok_or(CdrError::Truncated)?;
        self.pos += N;
        Ok(b.try_into().expect("length checked"))
    }
    pub fn u8(&mut self) -> Result<u8, CdrError> {
        Ok(self.take::<1>()?[0])
    }
    pub fn bool(&mut self) -> Result<bool, CdrError> {
        Ok(self.u8()? != 0)
    }
    pub fn u32(&mut self) -> Result<u32, CdrError> {
        self.align(4);
        Ok(u32::from_le_bytes(self.take()?))
    }
    pub fn i32(&mut self) -> Result<i32, CdrError> {
        self.align(4);
        Ok(i32::from_le_bytes(self.take()?))
    }
    pub fn u64(&mut self) -> Result<u64, CdrError> {
        self.align(8);
        Ok(u64::from_le_bytes(self.take()?))
    }
    pub fn f64(&mut self) -> Result<f64, CdrError> {
        self.align(8);
        Ok(f64::from_le_bytes(self.take()?))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn alignment_is_relative_to_the_body() {
        let mut b = Vec::new();
        let mut w = Writer::new(&mut b);
        w.u8(7);
        w.u64(0x0102030405060708);
        w.string("ab");
        assert_eq!(b.len(), 4 + 8 + 8 + 4 + 3);
        assert_eq!(&b[4..5], &[7]);
        let mut r = Reader::new(&b).unwrap();
        assert_eq!(r.u8().unwrap(), 7);
        assert_eq!(r.u64().unwrap(), 0x0102030405060708);
        assert_eq!(r.u32().unwrap(), 3);
        assert_eq!(Reader::new(&b[..3]).err(), Some(CdrError::Truncated));
    }
}
