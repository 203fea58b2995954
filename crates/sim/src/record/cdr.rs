//! A small CDR (XCDR1, little endian) encoder and decoder: the serialisation of ROS 2
//! messages (`message_encoding: cdr`).
//!
//! A message starts with the 4-byte encapsulation header `00 01 00 00` (CDR_LE, no
//! options); every primitive is aligned to its own size relative to the end of that header;
//! a string is a `u32` length counting its terminating NUL, the bytes and the NUL; a
//! sequence is a `u32` element count and the elements; fixed arrays have no count.

/// The encapsulation header of little-endian plain CDR.
pub const HEADER: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

/// Builds one CDR message.
#[derive(Clone, Debug)]
pub struct CdrWriter {
    buf: Vec<u8>,
}

impl Default for CdrWriter {
    fn default() -> Self {
        Self::new()
    }
}

impl CdrWriter {
    /// An empty message (just the encapsulation header).
    pub fn new() -> Self {
        let mut buf = Vec::with_capacity(256);
        buf.extend_from_slice(&HEADER);
        Self { buf }
    }

    /// Starts over, keeping the buffer's capacity.
    pub fn clear(&mut self) {
        self.buf.clear();
        self.buf.extend_from_slice(&HEADER);
    }

    /// The bytes written so far, header included.
    pub fn bytes(&self) -> &[u8] {
        &self.buf
    }

    /// The finished message.
    pub fn into_bytes(self) -> Vec<u8> {
        self.buf
    }

    fn align(&mut self, n: usize) {
        let pos = self.buf.len() - HEADER.len();
        let pad = (n - pos % n) % n;
        self.buf.resize(self.buf.len() + pad, 0);
    }

    /// A `uint8` (or `byte`, `char`).
    pub fn u8(&mut self, v: u8) {
        self.buf.push(v);
    }

    /// A `bool`.
    pub fn bool(&mut self, v: bool) {
        self.buf.push(u8::from(v));
    }

    /// A `uint32`.
    pub fn u32(&mut self, v: u32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    /// An `int32`.
    pub fn i32(&mut self, v: i32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    /// An `int64`.
    pub fn i64(&mut self, v: i64) {
        self.align(8);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    /// A `float32`.
    pub fn f32(&mut self, v: f32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    /// A `float64`.
    pub fn f64(&mut self, v: f64) {
        self.align(8);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    /// A `string`.
    pub fn string(&mut self, s: &str) {
        self.u32(s.len() as u32 + 1);
        self.buf.extend_from_slice(s.as_bytes());
        self.buf.push(0);
    }

    /// A sequence's element count.
    pub fn len(&mut self, n: usize) {
        self.u32(n as u32);
    }

    /// A `float64[]`.
    pub fn f64_seq(&mut self, v: &[f64]) {
        self.len(v.len());
        if !v.is_empty() {
            self.align(8);
        }
        for x in v {
            self.buf.extend_from_slice(&x.to_le_bytes());
        }
    }

    /// A `uint32[]`.
    pub fn u32_seq(&mut self, v: &[u32]) {
        self.len(v.len());
        for x in v {
            self.buf.extend_from_slice(&x.to_le_bytes());
        }
    }

    /// A `uint8[]`.
    pub fn u8_seq(&mut self, v: &[u8]) {
        self.len(v.len());
        self.buf.extend_from_slice(v);
    }

    /// A `bool[]`.
    pub fn bool_seq(&mut self, v: &[bool]) {
        self.len(v.len());
        self.buf.extend(v.iter().map(|&b| u8::from(b)));
    }

    /// A `string[]`.
    pub fn string_seq<S: AsRef<str>>(&mut self, v: &[S]) {
        self.len(v.len());
        for s in v {
            self.string(s.as_ref());
        }
    }
}

/// Why a CDR message could not be decoded.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("CDR byte {offset}: {message}")]
pub struct CdrError {
    /// Byte offset in the message (header included).
    pub offset: usize,
    /// What is wrong.
    pub message: String,
}

/// Reads one CDR message.
#[derive(Clone, Debug)]
pub struct CdrReader<'a> {
    buf: &'a [u8],
    pos: usize,
}

impl<'a> CdrReader<'a> {
    /// A reader of `buf`, which must start with a little-endian CDR encapsulation header.
    pub fn new(buf: &'a [u8]) -> Result<Self, CdrError> {
        if buf.len() < 4 {
            return Err(CdrError {
                offset: 0,
                message: format!(
                    "{} bytes: too short for the encapsulation header",
                    buf.len()
                ),
            });
        }
        if buf[0] != 0 || buf[1] != 1 {
            return Err(CdrError {
                offset: 0,
                message: format!(
                    "encapsulation {:02x} {:02x}: only little-endian plain CDR (00 01) is read",
                    buf[0], buf[1]
                ),
            });
        }
        Ok(Self { buf, pos: 4 })
    }

    fn err(&self, message: impl Into<String>) -> CdrError {
        CdrError {
            offset: self.pos,
            message: message.into(),
        }
    }

    fn align(&mut self, n: usize) {
        let rel = self.pos - HEADER.len();
        self.pos += (n - rel % n) % n;
    }

    fn take(&mut self, n: usize, what: &str) -> Result<&'a [u8], CdrError> {
        if self.pos + n > self.buf.len() {
            return Err(self.err(format!(
                "message ends inside {what} ({} bytes needed, {} left)",
                n,
                self.buf.len().saturating_sub(self.pos)
            )));
        }
        let s = &self.buf[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }

    /// Bytes not yet read.
    pub fn remaining(&self) -> usize {
        self.buf.len().saturating_sub(self.pos)
    }

    /// A `uint8`.
    pub fn u8(&mut self) -> Result<u8, CdrError> {
        Ok(self.take(1, "a uint8")?[0])
    }

    /// A `bool`.
    pub fn bool(&mut self) -> Result<bool, CdrError> {
        match self.u8()? {
            0 => Ok(false),
            1 => Ok(true),
            v => Err(self.err(format!("bool byte is {v}, not 0 or 1"))),
        }
    }

    /// A `uint32`.
    pub fn u32(&mut self) -> Result<u32, CdrError> {
        self.align(4);
        Ok(u32::from_le_bytes(
            self.take(4, "a uint32")?.try_into().unwrap(),
        ))
    }

    /// An `int32`.
    pub fn i32(&mut self) -> Result<i32, CdrError> {
        self.align(4);
        Ok(i32::from_le_bytes(
            self.take(4, "an int32")?.try_into().unwrap(),
        ))
    }

    /// An `int64`.
    pub fn i64(&mut self) -> Result<i64, CdrError> {
        self.align(8);
        Ok(i64::from_le_bytes(
            self.take(8, "an int64")?.try_into().unwrap(),
        ))
    }

    /// A `float32`.
    pub fn f32(&mut self) -> Result<f32, CdrError> {
        self.align(4);
        Ok(f32::from_le_bytes(
            self.take(4, "a float32")?.try_into().unwrap(),
        ))
    }

    /// A `float64`.
    pub fn f64(&mut self) -> Result<f64, CdrError> {
        self.align(8);
        Ok(f64::from_le_bytes(
            self.take(8, "a float64")?.try_into().unwrap(),
        ))
    }

    /// A `string`.
    pub fn string(&mut self) -> Result<String, CdrError> {
        let n = self.u32()? as usize;
        if n == 0 {
            return Ok(String::new());
        }
        let b = self.take(n, "a string")?;
        let body = match b.split_last() {
            Some((0, body)) => body,
            _ => return Err(self.err("string is not NUL-terminated")),
        };
        String::from_utf8(body.to_vec()).map_err(|_| self.err("string is not UTF-8"))
    }

    /// A sequence's element count, checked against the bytes left (`min_size` bytes per
    /// element at least).
    pub fn len(&mut self, min_size: usize) -> Result<usize, CdrError> {
        let n = self.u32()? as usize;
        if n.saturating_mul(min_size) > self.remaining() {
            return Err(self.err(format!(
                "sequence of {n} elements does not fit in the {} bytes left",
                self.remaining()
            )));
        }
        Ok(n)
    }

    /// A `float64[]`.
    pub fn f64_seq(&mut self) -> Result<Vec<f64>, CdrError> {
        let n = self.u32()? as usize;
        if n > 0 {
            self.align(8);
        }
        let b = self.take(n.saturating_mul(8), "a float64[]")?;
        Ok(b.chunks_exact(8)
            .map(|c| f64::from_le_bytes(c.try_into().unwrap()))
            .collect())
    }

    /// A `uint32[]`.
    pub fn u32_seq(&mut self) -> Result<Vec<u32>, CdrError> {
        let n = self.u32()? as usize;
        let b = self.take(n.saturating_mul(4), "a uint32[]")?;
        Ok(b.chunks_exact(4)
            .map(|c| u32::from_le_bytes(c.try_into().unwrap()))
            .collect())
    }

    /// A `uint8[]`.
    pub fn u8_seq(&mut self) -> Result<Vec<u8>, CdrError> {
        let n = self.u32()? as usize;
        Ok(self.take(n, "a uint8[]")?.to_vec())
    }

    /// A `bool[]`.
    pub fn bool_seq(&mut self) -> Result<Vec<bool>, CdrError> {
        let n = self.len(1)?;
        (0..n).map(|_| self.bool()).collect()
    }

    /// A `string[]`.
    pub fn string_seq(&mut self) -> Result<Vec<String>, CdrError> {
        let n = self.len(5)?;
        (0..n).map(|_| self.string()).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn alignment_is_relative_to_the_end_of_the_header() {
        let mut w = CdrWriter::new();
        w.u8(7);
        w.f64(1.5);
        w.string("ab");
        w.i32(-2);
        let b = w.into_bytes();
        // header, u8, 7 bytes of padding, f64, u32 len 3, "ab\0", 1 byte pad, i32.
        assert_eq!(&b[..5], &[0, 1, 0, 0, 7]);
        assert_eq!(&b[12..20], &1.5f64.to_le_bytes());
        assert_eq!(&b[20..24], &3u32.to_le_bytes());
        assert_eq!(&b[24..27], b"ab\0");
        assert_eq!(&b[28..32], &(-2i32).to_le_bytes());
        assert_eq!(b.len(), 32);
        let mut r = CdrReader::new(&b).unwrap();
        assert_eq!(r.u8().unwrap(), 7);
        assert_eq!(r.f64().unwrap(), 1.5);
        assert_eq!(r.string().unwrap(), "ab");
        assert_eq!(r.i32().unwrap(), -2);
        assert_eq!(r.remaining(), 0);
        let e = r.f64().unwrap_err();
        assert!(e.message.contains("ends inside a float64"), "{e}");
    }
}
