//! PLY, the one reader and header writer for every PLY the project reads or writes: fused
//! points (ours and COLMAP's), meshes, 3DGS splats.
//!
//! The reader takes ascii and binary files of either endianness, any element order and any
//! scalar or list property types; callers ask for the rows of one element by name. Counts and
//! list lengths come from the file and are checked against its size before anything is
//! allocated from them.

use std::io::Write;
use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
pub enum PlyError {
    #[error("{}: {message}", path.display())]
    Format { path: PathBuf, message: String },
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
}

impl PlyError {
    pub fn format(path: &Path, message: impl Into<String>) -> Self {
        PlyError::Format {
            path: path.to_path_buf(),
            message: message.into(),
        }
    }
}

/// A property's value type.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Scalar {
    fn parse(s: &str) -> Option<Scalar> {
        Some(match s {
            "char" | "int8" => Scalar::I8,
            "uchar" | "uint8" => Scalar::U8,
            "short" | "int16" => Scalar::I16,
            "ushort" | "uint16" => Scalar::U16,
            "int" | "int32" => Scalar::I32,
            "uint" | "uint32" => Scalar::U32,
            "float" | "float32" => Scalar::F32,
            "double" | "float64" => Scalar::F64,
            _ => return None,
        })
    }

    pub fn size(self) -> usize {
        match self {
            Scalar::I8 | Scalar::U8 => 1,
            Scalar::I16 | Scalar::U16 => 2,
            Scalar::I32 | Scalar::U32 | Scalar::F32 => 4,
            Scalar::F64 => 8,
        }
    }

    /// The value at the start of `b` (which holds at least [`Scalar::size`] bytes).
    fn read(self, b: &[u8], little: bool) -> f64 {
        macro_rules! get {
            ($t:ty) => {{
                let a = b[..std::mem::size_of::<$t>()].try_into().unwrap();
                (if little {
                    <$t>::from_le_bytes(a)
                } else {
                    <$t>::from_be_bytes(a)
                }) as f64
            }};
        }
        match self {
            Scalar::I8 => b[0] as i8 as f64,
            Scalar::U8 => b[0] as f64,
            Scalar::I16 => get!(i16),
            Scalar::U16 => get!(u16),
            Scalar::I32 => get!(i32),
            Scalar::U32 => get!(u32),
            Scalar::F32 => get!(f32),
            Scalar::F64 => get!(f64),
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct Property {
    pub name: String,
    pub scalar: Scalar,
    /// For list properties, the count type.
    pub list: Option<Scalar>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Element {
    pub name: String,
    pub count: usize,
    pub properties: Vec<Property>,
}

impl Element {
    /// Index of the scalar (non-list) property `name`.
    pub fn scalar(&self, name: &str) -> Option<usize> {
        self.properties
            .iter()
            .position(|p| p.name == name && p.list.is_none())
    }

    /// Indices of all of `names` as scalar properties, or None if one is missing.
    pub fn scalars<const N: usize>(&self, names: [&str; N]) -> Option<[usize; N]> {
        let found = names.map(|n| self.scalar(n));
        found
            .iter()
            .all(Option::is_some)
            .then(|| found.map(Option::unwrap))
    }

    /// Index of the list property `name`.
    pub fn list(&self, name: &str) -> Option<usize> {
        self.properties
            .iter()
            .position(|p| p.name == name && p.list.is_some())
    }

    /// Bytes of one record when it has no list properties (binary formats).
    fn fixed_size(&self) -> Option<usize> {
        self.properties
            .iter()
            .map(|p| p.list.is_none().then_some(p.scalar.size()))
            .sum()
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Encoding {
    Ascii,
    Binary { little: bool },
}

/// One record of an element: `values[k]` is scalar property k (for a list property, its
/// length) and `lists[k]` the values of list property k (empty for scalars).
#[derive(Debug, Default)]
pub struct Row {
    pub values: Vec<f64>,
    pub lists: Vec<Vec<f64>>,
}

/// A PLY file in memory: its header and its bytes.
pub struct PlyFile {
    path: PathBuf,
    bytes: Vec<u8>,
    body: usize,
    encoding: Encoding,
    pub elements: Vec<Element>,
}

impl PlyFile {
    pub fn read(path: &Path) -> Result<Self, PlyError> {
        let bytes = std::fs::read(path).map_err(|source| PlyError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::parse(path, bytes)
    }

    /// Parses the header of `bytes` (`path` names the file in errors).
    pub fn parse(path: &Path, bytes: Vec<u8>) -> Result<Self, PlyError> {
        let bad = |m: String| PlyError::format(path, m);
        let end = bytes
            .windows(10)
            .position(|w| w == b"end_header")
            .ok_or_else(|| bad("no end_header".into()))?;
        let header =
            std::str::from_utf8(&bytes[..end]).map_err(|_| bad("header is not text".into()))?;
        let mut body = end + 10;
        // The line ending after end_header: "\n" or "\r\n".
        if bytes.get(body) == Some(&b'\r') {
            body += 1;
        }
        if bytes.get(body) == Some(&b'\n') {
            body += 1;
        }
        let mut lines = header.lines();
        if lines.next().map(str::trim) != Some("ply") {
            return Err(bad("not a PLY file".into()));
        }
        let mut format = "";
        let mut elements: Vec<Element> = Vec::new();
        for line in lines {
            let f: Vec<&str> = line.split_whitespace().collect();
            match f.first().copied() {
                Some("format") => format = f.get(1).copied().unwrap_or(""),
                Some("element") => {
                    let count = f
                        .get(2)
                        .and_then(|c| c.parse().ok())
                        .ok_or_else(|| bad(format!("bad element line {line:?}")))?;
                    elements.push(Element {
                        name: f.get(1).unwrap_or(&"").to_string(),
                        count,
                        properties: Vec::new(),
                    });
                }
                Some("property") => {
                    let el = elements
                        .last_mut()
                        .ok_or_else(|| bad("property before any element".into()))?;
                    let prop = if f.get(1) == Some(&"list") {
                        let (Some(c), Some(t), Some(n)) = (
                            f.get(2).and_then(|s| Scalar::parse(s)),
                            f.get(3).and_then(|s| Scalar::parse(s)),
                            f.get(4),
                        ) else {
                            return Err(bad(format!("bad list property {line:?}")));
                        };
                        Property {
                            name: n.to_string(),
                            scalar: t,
                            list: Some(c),
                        }
                    } else {
                        let (Some(t), Some(n)) =
                            (f.get(1).and_then(|s| Scalar::parse(s)), f.get(2))
                        else {
                            return Err(bad(format!("bad property {line:?}")));
                        };
                        Property {
                            name: n.to_string(),
                            scalar: t,
                            list: None,
                        }
                    };
                    el.properties.push(prop);
                }
                _ => {}
            }
        }
        let encoding = match format {
            "binary_little_endian" => Encoding::Binary { little: true },
            "binary_big_endian" => Encoding::Binary { little: false },
            "ascii" => Encoding::Ascii,
            other => return Err(bad(format!("unsupported format {other:?}"))),
        };
        // A count the body cannot hold is an error now (it would size allocations later).
        let available = bytes.len() - body;
        for e in &elements {
            // The fewest bytes a record takes; `slack` for an ascii file whose last line has
            // no newline.
            let (min_record, slack) = match encoding {
                Encoding::Binary { .. } => (
                    e.properties
                        .iter()
                        .map(|p| p.list.unwrap_or(p.scalar).size())
                        .sum::<usize>(),
                    0,
                ),
                // In ascii, a token of at least one character and a separator per property
                // (a record without properties is still a line). Counting one byte per record
                // let a 10 MB file make the 3DGS reader reserve 2.4 GB (found with fuzz/).
                Encoding::Ascii if !e.properties.is_empty() => (2 * e.properties.len(), 1),
                Encoding::Ascii => (1, 0),
            };
            if e.count.saturating_mul(min_record.max(1)) > available + slack {
                return Err(bad(format!(
                    "element {} declares {} records, more than the file holds",
                    e.name, e.count
                )));
            }
        }
        Ok(Self {
            path: path.to_path_buf(),
            bytes,
            body,
            encoding,
            elements,
        })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    pub fn element(&self, name: &str) -> Option<&Element> {
        self.elements.iter().find(|e| e.name == name)
    }

    fn bad(&self, m: String) -> PlyError {
        PlyError::format(&self.path, m)
    }

    /// Calls `f(i, row)` for every record `i` of the element `name`, in file order.
    pub fn rows(
        &self,
        name: &str,
        mut f: impl FnMut(usize, &Row) -> Result<(), PlyError>,
    ) -> Result<(), PlyError> {
        let target = self
            .elements
            .iter()
            .position(|e| e.name == name)
            .ok_or_else(|| self.bad(format!("no {name} element")))?;
        let el = &self.elements[target];
        let mut row = Row {
            values: vec![0.0; el.properties.len()],
            lists: vec![Vec::new(); el.properties.len()],
        };
        match self.encoding {
            Encoding::Binary { little } => {
                let mut pos = self.body;
                for e in &self.elements[..target] {
                    pos = self.skip_binary(e, pos, little)?;
                }
                for i in 0..el.count {
                    pos = self.read_binary(el, pos, little, &mut row, i)?;
                    f(i, &row)?;
                }
            }
            Encoding::Ascii => {
                let text = std::str::from_utf8(&self.bytes[self.body..])
                    .map_err(|_| self.bad("ascii body is not text".into()))?;
                let mut lines = text.lines().filter(|l| !l.trim().is_empty());
                for e in &self.elements[..target] {
                    for _ in 0..e.count {
                        lines.next();
                    }
                }
                for i in 0..el.count {
                    let line = lines
                        .next()
                        .ok_or_else(|| self.bad(format!("missing {name} {i}")))?;
                    self.read_ascii(el, line, &mut row, i)?;
                    f(i, &row)?;
                }
            }
        }
        Ok(())
    }

    fn take(&self, pos: usize, n: usize, what: &str, i: usize) -> Result<&[u8], PlyError> {
        pos.checked_add(n)
            .and_then(|end| self.bytes.get(pos..end))
            .ok_or_else(|| self.bad(format!("truncated data at {what} {i}")))
    }

    fn skip_binary(&self, e: &Element, mut pos: usize, little: bool) -> Result<usize, PlyError> {
        if let Some(size) = e.fixed_size() {
            let n = e.count.checked_mul(size);
            return n
                .and_then(|n| pos.checked_add(n))
                .filter(|&end| end <= self.bytes.len())
                .ok_or_else(|| self.bad(format!("truncated data in {}", e.name)));
        }
        for i in 0..e.count {
            for p in &e.properties {
                pos = match p.list {
                    None => {
                        self.take(pos, p.scalar.size(), &e.name, i)?;
                        pos + p.scalar.size()
                    }
                    Some(c) => {
                        let n = c.read(self.take(pos, c.size(), &e.name, i)?, little) as usize;
                        let len = n
                            .checked_mul(p.scalar.size())
                            .ok_or_else(|| self.bad(format!("bad list length in {}", e.name)))?;
                        self.take(pos + c.size(), len, &e.name, i)?;
                        pos + c.size() + len
                    }
                };
            }
        }
        Ok(pos)
    }

    fn read_binary(
        &self,
        el: &Element,
        mut pos: usize,
        little: bool,
        row: &mut Row,
        i: usize,
    ) -> Result<usize, PlyError> {
        for (k, p) in el.properties.iter().enumerate() {
            match p.list {
                None => {
                    row.values[k] = p
                        .scalar
                        .read(self.take(pos, p.scalar.size(), &el.name, i)?, little);
                    pos += p.scalar.size();
                }
                Some(c) => {
                    let count = c.read(self.take(pos, c.size(), &el.name, i)?, little);
                    if count.is_nan() || count < 0.0 {
                        return Err(self.bad(format!("negative list length at {} {i}", el.name)));
                    }
                    let n = count as usize;
                    pos += c.size();
                    let size = p.scalar.size();
                    let data = self.take(
                        pos,
                        n.checked_mul(size).ok_or_else(|| {
                            self.bad(format!("bad list length at {} {i}", el.name))
                        })?,
                        &el.name,
                        i,
                    )?;
                    row.values[k] = n as f64;
                    let list = &mut row.lists[k];
                    list.clear();
                    list.extend(data.chunks_exact(size).map(|b| p.scalar.read(b, little)));
                    pos += n * size;
                }
            }
        }
        Ok(pos)
    }

    fn read_ascii(
        &self,
        el: &Element,
        line: &str,
        row: &mut Row,
        i: usize,
    ) -> Result<(), PlyError> {
        let mut tokens = line.split_whitespace();
        let mut next = |what: &str| -> Result<f64, PlyError> {
            tokens
                .next()
                .and_then(|t| t.parse().ok())
                .ok_or_else(|| self.bad(format!("{} {i}: bad value for {what}", el.name)))
        };
        for (k, p) in el.properties.iter().enumerate() {
            let v = next(&p.name)?;
            row.values[k] = v;
            if p.list.is_some() {
                if !(v >= 0.0 && v <= line.len() as f64) {
                    return Err(self.bad(format!("{} {i}: bad list length {v}", el.name)));
                }
                let list = &mut row.lists[k];
                list.clear();
                for _ in 0..v as usize {
                    list.push(next(&p.name)?);
                }
            }
        }
        Ok(())
    }
}

/// One element of a header to write: `properties` are the text after `property `, e.g.
/// `"float x"` or `"list uchar uint vertex_indices"`.
pub struct HeaderElement<'a> {
    pub name: &'a str,
    pub count: usize,
    pub properties: &'a [&'a str],
}

/// Writes a `binary_little_endian 1.0` header, with an optional comment line.
pub fn write_binary_header(
    w: &mut impl Write,
    comment: Option<&str>,
    elements: &[HeaderElement],
) -> std::io::Result<()> {
    write!(w, "ply\nformat binary_little_endian 1.0\n")?;
    if let Some(c) = comment {
        writeln!(w, "comment {c}")?;
    }
    for e in elements {
        writeln!(w, "element {} {}", e.name, e.count)?;
        for p in e.properties {
            writeln!(w, "property {p}")?;
        }
    }
    writeln!(w, "end_header")
}

/// The comment our writers put in every PLY they write.
pub const COMMENT: &str = "written by comvs";

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(bytes: &[u8]) -> Result<PlyFile, PlyError> {
        PlyFile::parse(Path::new("t.ply"), bytes.to_vec())
    }

    fn vertices(f: &PlyFile) -> Vec<Vec<f64>> {
        let mut out = Vec::new();
        f.rows("vertex", |_, r| {
            out.push(r.values.clone());
            Ok(())
        })
        .unwrap();
        out
    }

    #[test]
    fn ascii_and_binary_of_either_endianness() {
        let ascii = b"ply\nformat ascii 1.0\nelement face 1\nproperty list uchar int vertex_indices\n\
            element vertex 2\nproperty float x\nproperty uchar red\nend_header\n3 0 1 2\n1.5 7\n-2 255\n";
        let f = parse(ascii).unwrap();
        assert_eq!(vertices(&f), vec![vec![1.5, 7.0], vec![-2.0, 255.0]]);
        let mut faces = Vec::new();
        f.rows("face", |_, r| {
            faces.push(r.lists[0].clone());
            Ok(())
        })
        .unwrap();
        assert_eq!(faces, vec![vec![0.0, 1.0, 2.0]]);

        for little in [true, false] {
            let mut b = format!(
                "ply\nformat binary_{}_endian 1.0\nelement face 1\nproperty list uchar int vertex_indices\n\
                 element vertex 1\nproperty double x\nproperty short y\nend_header\r\n",
                if little { "little" } else { "big" }
            )
            .into_bytes();
            b.push(2);
            for v in [4i32, 5] {
                b.extend(if little {
                    v.to_le_bytes()
                } else {
                    v.to_be_bytes()
                });
            }
            b.extend(if little {
                0.25f64.to_le_bytes()
            } else {
                0.25f64.to_be_bytes()
            });
            b.extend(if little {
                (-3i16).to_le_bytes()
            } else {
                (-3i16).to_be_bytes()
            });
            let f = parse(&b).unwrap();
            assert_eq!(vertices(&f), vec![vec![0.25, -3.0]], "little={little}");
        }
    }

    #[test]
    fn header_writer_round_trips() {
        let mut b = Vec::new();
        write_binary_header(
            &mut b,
            Some(COMMENT),
            &[HeaderElement {
                name: "vertex",
                count: 1,
                properties: &["float x", "uchar red"],
            }],
        )
        .unwrap();
        assert_eq!(
            String::from_utf8(b.clone()).unwrap(),
            "ply\nformat binary_little_endian 1.0\ncomment written by comvs\nelement vertex 1\n\
             property float x\nproperty uchar red\nend_header\n"
        );
        b.extend(2.5f32.to_le_bytes());
        b.push(9);
        let f = parse(&b).unwrap();
        assert_eq!(
            f.element("vertex").unwrap().scalars(["red", "x"]),
            Some([1, 0])
        );
        assert_eq!(vertices(&f), vec![vec![2.5, 9.0]]);
    }

    #[test]
    fn malformed_files_are_errors_not_panics_or_huge_allocations() {
        let cases: &[&[u8]] = &[
            b"",
            b"ply\n",
            b"nope\nend_header\n",
            b"ply\nformat binary_little_endian 1.0\nelement vertex 18446744073709551615\nproperty float x\nend_header\n",
            b"ply\nformat binary_little_endian 1.0\nelement vertex 2\nproperty float x\nend_header\n\0\0\0\0",
            b"ply\nformat binary_little_endian 1.0\nelement face 1\nproperty list uint uint v\nelement vertex 0\nend_header\n\xff\xff\xff\xff",
            b"ply\nformat ascii 1.0\nelement vertex 1\nproperty list uchar float x\nend_header\n99999999999 1\n",
            b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nend_header\nabc\n",
            b"ply\nformat xml 1.0\nend_header\n",
            b"ply\nproperty float x\nend_header\n",
        ];
        for c in cases {
            let r = parse(c).and_then(|f| f.rows("vertex", |_, _| Ok(())));
            assert!(r.is_err(), "{:?}", String::from_utf8_lossy(c));
        }
    }

    /// Fuzzing (fuzz/, gaussian_ply): an ascii header may not declare more records than its
    /// body can hold at two bytes per property, since callers reserve memory per record.
    #[test]
    fn ascii_record_count_is_checked_against_the_body_per_property() {
        let header = |n: usize| {
            format!(
                "ply\nformat ascii 1.0\nelement vertex {n}\nproperty float x\n\
                 property float y\nproperty float z\nend_header\n"
            )
            .into_bytes()
        };
        // 64 records of 3 properties in 64 bytes: refused before anything is sized from it.
        let mut b = header(64);
        b.extend([b'\n'; 64]);
        let err = parse(&b).err().expect("a count the body cannot hold");
        assert!(
            err.to_string().contains("more than the file holds"),
            "{err}"
        );
        // The tightest bodies that do hold them, with and without the last newline.
        for body in [&b"1 2 3\n4 5 6\n"[..], b"1 2 3\n4 5 6"] {
            let mut b = header(2);
            b.extend(body);
            let f = parse(&b).unwrap();
            assert_eq!(vertices(&f), vec![vec![1.0, 2.0, 3.0], vec![4.0, 5.0, 6.0]]);
        }
        let mut b = header(3);
        b.extend(b"1 2 3\n4 5 6");
        assert!(parse(&b).is_err());
    }
}
